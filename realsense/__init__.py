"""Live Intel RealSense cameras as a source of frames (the ``[realsense]`` extra: pyrealsense2,
imported only when a camera is opened)."""
