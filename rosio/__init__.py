"""Robot I/O for recordings: RGB-D frames and poses from ROS 1 bags and ROS 2 bags (SQLite or
MCAP storage), read with ``rosbags`` (the ``[ros]`` extra: ``pip install 'stairloc[ros]'``),
which is imported only when a bag is opened."""
