# The default bundle's detector (make models: from scratch on synthetic frames + stairs-rf):
# configs/train.yaml with the screened fine-tuning recipe yolov5_hyp_accumulate (docs/training.md):
# YOLOv5's linear lr decay and its warm-up ramp of batches per optimiser step; the design card's
# augmentations (crop, exposure, shadow, blur, noise) off. Fields left out keep train.yaml's values.
schedule: linear
warmup_accumulate: true
augment:
  crop: {p: 0.0}
  exposure: {p: 0.0}
  shadow: {p: 0.0}
  blur: {p: 0.0}
  noise: {p: 0.0}
