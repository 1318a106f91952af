# Detector training: optimiser, schedule, loss gains and augmentation (stairloc train --hyp).
# Values are YOLOv5's published defaults for training from scratch where they exist; the shadow,
# exposure, blur, noise and crop augmentations are the design card's additions.
optimizer: sgd          # sgd | adamw
lr0: 0.01               # initial learning rate (adamw: use ~0.001)
lrf: 0.01               # final learning rate = lr0 * lrf
momentum: 0.937         # SGD momentum / Adam beta1
weight_decay: 0.0005    # scaled by batch * accumulate / nbs
schedule: cosine        # cosine | linear
warmup_epochs: 3.0
warmup_momentum: 0.8
warmup_bias_lr: 0.1
nbs: 64                 # nominal batch: gradients are accumulated up to it
ema_decay: 0.9999       # EMA of the weights, ramped in over ~ema_tau updates
ema_tau: 2000
close_mosaic: 0         # turn mosaic off for the last N epochs
pretrained_head: box_rows  # fine-tuning into other classes: box_rows (copy the head's box and
                           # objectness rows) | fresh (a new head, as YOLOv5 does)
autoanchor: true        # new anchors where fewer than 98% of the training boxes fit one
warmup_accumulate: false  # true: during warm-up accumulate 1 batch at first, up to nbs/batch
loss:
  box: 0.05
  obj: 1.0
  cls: 0.5
  anchor_t: 4.0         # a target matches anchors whose w and h ratios are within this
  assign_unmatched: false  # true: a target no anchor matches gets its closest one anyway
  label_smoothing: 0.0
augment:
  # geometric, per image on the CPU (boxes follow)
  mosaic:   {p: 1.0}
  affine:   {p: 1.0, scale: 0.5, translate: 0.1}
  crop:     {p: 0.3, min_side: 0.6}
  # batched on the training device (kornia)
  fliplr:   {p: 0.5}
  hsv:      {p: 1.0, h: 0.015, s: 0.7, v: 0.4}
  exposure: {p: 0.5, gamma_min: 0.5, gamma_max: 2.0, brightness: 0.15, contrast: 0.3}
  shadow:   {p: 0.3, strength_min: 0.3, strength_max: 0.7, vertices_min: 3, vertices_max: 7,
             softness: 0.03}
  blur:     {p: 0.2, motion_min: 3, motion_max: 11, defocus_min: 1, defocus_max: 4}
  noise:    {p: 0.2, std: 0.04}
