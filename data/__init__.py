"""Data for the detector: YOLO datasets and importers, augmentation, and the synthetic RGB-D
staircases (``synth/``, numpy + OpenCV only). Builds on ``stairloc.inference`` only."""
