"""Torch models (YOLOv5, M-LSD-tiny), checkpoints, the detection loss, the trainer and its
metrics. Needs the [train] extra; builds on ``stairloc.data`` and ``stairloc.inference``."""
