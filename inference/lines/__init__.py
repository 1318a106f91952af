"""Line-segment backends behind one protocol (:mod:`.base`): OpenCV's LSD and M-LSD in ONNX."""
