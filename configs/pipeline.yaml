# stairloc pipeline configuration (the default). Units: metres, pixels, degrees as named.
# Every field is optional; missing fields take these values.

depth:                      # depth read along each segment
  window_px: 5              # pixels looked at on each side of a segment ...
  min_offset_px: 2          # ... starting this far from it (flying pixels sit next to edges)
  min_range_m: 0.1          # closer is a hole
  max_range_m: 10.0         # farther is a hole
  min_side_valid: 3         # valid pixels a side needs (of window_px)
  jump_abs_m: 0.04          # a depth jump across the edge is at least this ...
  jump_rel: 0.03            # ... or this fraction of the depth (or 4 sigma of the noise)
  noise_z2: 0.0022          # depth noise sigma = noise_z2 * z^2 (D455 at 640x480: 0.08 px, 95 mm)
  noise_from_frame: false   # true: noise_z2 raised to what each frame's flat surfaces show
  snap_px: 0                # >0: samples move up to this far across a segment onto a depth edge
  stop_at_jump: false       # true: each side's pixels stop at the first depth jump on it
  surface_band_px: [0, 0]   # e.g. [4, 8]: a segment's depth from one plane fitted to the surface this far beside it

lines:
  backend: lsd              # 'lsd' (OpenCV, no weights) or the path of an M-LSD ONNX model
  min_length_px: 15         # shorter segments are ignored (full-image pixels; LSD's before merging, M-LSD's after)
  merge: true               # join collinear pieces of one edge ...
  merge_angle_deg: 2.0      # ... whose angles differ by at most this,
  merge_distance_px: 2.0    # ... whose ends lie this close to the other's line,
  merge_gap_px: 25.0        # ... and that are at most this far apart along it
  mlsd:                     # M-LSD decoding (the published defaults)
    score_threshold: 0.10
    length_threshold: 20.0  # output-map pixels at 512 input (a 256 grid), scaled with the input
    top_k: 200
    input_size: 512         # a model exported with a dynamic size (every bundle's) sees a region
    min_input_size: 256     # at its own resolution within these (multiples of 32); a fixed one at its own
  depth_edges:              # segments of the depth image's level surfaces (treads vs risers)
    mode: fallback          # only where the image's segments give no stair; or always, never
    window_px: 7            # plane fitted per pixel over this square (inverse depth)
    min_support: 0.5        # share of the window that needs a depth
    min_contrast: 0.4       # levelness differs by this across a kept segment (0..1) ...
    contrast_offset_px: 3.0 # ... this far to either side
    max_side_px: 320        # larger regions are sampled every n-th pixel
    snap_px: 6              # each half moved up to this far onto the depth profile's break
    lsd_scale: 0.5          # LSD's own scale on the levelness image

parallel:                   # RANSAC of the parallel majority of segments (the nosings)
  method: vanishing_point   # or 'angle' (the paper's slope RANSAC)
  tolerance_deg: 3.0
  iterations: 500
  seed: 0
  max_hypotheses: 2         # consensus sets tried, largest first

geometry:
  min_points_per_segment: 8
  min_depth_fraction: 0.3   # of a segment's pixels that need a depth
  line_outlier_m: 0.03      # 3D line fit: points farther are outliers ...
  line_outlier_rel: 0.01    # ... or this fraction of the depth
  max_tilt_deg: 12.0        # a nosing is horizontal within this
  ground_angle_tolerance_deg: 6.0   # RANSAC of the lines on the ground
  same_nosing_distance_m: 0.08      # lines closer along the run are one nosing ...
  same_nosing_height_m: 0.06        # ... and, within this of its top line, part of it
  min_nosings: 3
  rise_range_m: [0.08, 0.25]
  run_range_m: [0.18, 0.45]
  step_tolerance_m: 0.05    # a nosing fits the step model within this ...
  step_tolerance_rel: 0.015 # ... plus this fraction of the distance
  ascending_floor_fraction: 0.5  # with a camera height: an ascending flight's nosing lower than this share of its rise above the floor is a floor edge, left out (0: off)
  hidden_step_tolerance: 0.25  # with a camera height: a first nosing seen k rises (within this share of one) above the floor has k-1 hidden steps below it ...
  max_hidden_steps: 3       # ... the first step is reported at the lowest, up to this many (0: off)
  floor_from_depth: true    # no camera height given: an ascending flight's floor seen in depth in front of it stands in for one
  direction_epsilon_m: 0.05 # the paper's epsilon: |height| below it is "level"
  brink_drop_min_m: 0.10    # a brink needs the surface beyond it this much lower
  brink_band_px: [4, 24]    # pixels beyond the brink looked at
  brink_min_fraction: 0.25  # of those that need a depth (or, below, count as unseen)
  brink_max_yaw_std_deg: 2.0  # a brink alone is reported only with a yaw this certain (1 sigma)
  brink_unseen_is_drop: true  # no depth within range beyond a brink bounds the drop from below
  endpoint_sigma_px: 1.5    # 1-sigma pixel error of a segment end (for width errors)
  max_extension_m: 1.0      # a nosing grows past its detected ends while depth shows it ...
  extension_max_gap_px: 8   # ... bridging gaps up to this many pixels (a railing post)
  extension_min_step_share: 0.5  # ... only where the depth step across it keeps its sign and this share of its size (0: off)
  extension_behind_occluders: true  # a step flight's nosings grow on behind a box or post in front of them to the edge beyond
  complete_max_steps: 20    # nosings the step model predicts beyond the last one, sought in depth
  complete_min_support: 0.5 # share of a predicted nosing's samples that must show an edge
  min_nosing_overlap: 0.3   # consecutive nosings share this much of the shorter one's extent
  max_see_through: 0.1      # refuse a flight when more of the depth between its nosings lies beyond them
  see_through_tolerance_m: 0.08  # ... farther than the farther nosing by this plus 3 sigma of noise
  see_through_min_samples: 20    # ... judged with at least this many depth samples
  see_through_riser_gaps: true   # ... not counting what one step of the flight shows through its open riser

detector:
  conf_threshold: 0.25      # a bundle made by `stairloc models` carries its detector's own (default: 0.28)
  iou_threshold: 0.45
  roi_margin: 0.05          # fraction of the box added on each side
  whole_image_on_miss: false  # true: no box and no depth brink -> the whole image (8x slower there)
  propose_on_refusal: true  # the detector's box gives no stair: a depth proposal's region elsewhere is tried too
  carry_frames: 5           # sequences: no box and no brink -> the last localized flight's region
  carry_margin: 0.15        #   (moved with the camera pose) for this many frames, widened by this

brink:                      # where the detector finds nothing: a floor edge with a drop beyond
  enabled: true             # it, from depth (a descending flight's brink), becomes the region
  step_px: 4                # depth sampled every step_px-th row and column
  floor_tolerance_m: 0.04   # a sample within this of the floor is floor
  max_distance_m: 6.0       # farther floor edges are not proposed
  min_columns: 0.08         # fraction of the sampled columns whose floor ends on the line
  line_tolerance_px: 12.0   # the columns' floor ends lie this close to one image line
  margin_px: 20             # region: the line plus this above, below and at its ends
  max_hole: 2               # samples without depth a floor run may cross
  confirm_angle_deg: 10.0   # an estimate counts only on the line and running along it
  edge_from_depth: true     # a lone brink in a region: measured along its whole floor edge in depth
  edge_step_px: 2           # every 2nd column of the region
  edge_beyond_px: 8         # rows above a column's floor end: half a drop, none floor
  edge_min_columns: 0.3     # fraction of the region's columns that end their floor on the edge
  edge_min_seen: 0.05       # share of those rows with depth (the drop is measured on what is seen)
  edge_line_tolerance_px: 3.0  # the columns' floor ends (and segments added) lie this close to one line
  edge_refine_px: 3         # each column's edge moved to the grey image's step within this many rows
  edge_max_gap_m: 1.0       # wider gaps along the edge split it (unless something stands in front)
  edge_past_region: 1.0     # the edge's ends are followed past the region's sides by this share of its width

rise:                       # where neither the detector nor the brink proposal finds a region:
  enabled: true             # treads going up from the floor, in depth (an ascending flight)
  column_step_px: 4         # every 4th column, every row
  row_gap_px: 2             # a sample is level against the one this many rows below it
  level_slope: 0.3          # level: height changes by at most this share of the ground distance
  min_tread_samples: 2      # level samples in a row that make a tread ...
  min_tread_share: 0.25     # ... and a quarter of the rows the shortest run spans there (not a noisy riser)
  same_level_m: 0.04        # treads closer in height than this are one
  rise_tolerance_m: 0.035   # the rises between a column's treads agree within this
  min_treads: 2             # treads above the floor a column must show (a bench or a kerb has one)
  min_riser_share: 0.3      # rows between two treads: this share of their riser's (not a ramp)
  min_columns: 5            # neighbouring columns that show the same steps
  max_distance_m: 6.0       # farther treads are not looked at
  margin_px: 20             # region: the treads' pixels plus this
  confirm_rise_m: 0.04      # an estimate counts only going up, with the proposal's rise within this

gravity:                    # when none is given (--gravity, --imu, --extrinsics): from the scene
  from_scene: true          # false: camera +y is assumed (and trusted)
  patch_fraction: 0.025     # plane patches of this fraction of the image width (16 px at 640)
  min_fill: 0.6             # share of a patch's pixels that need a depth
  max_residual: 0.02        # a patch is flat within this fraction of its depth (RMS)
  prior_cone_deg: 85.0      # "up" within this of camera -y (a floor faces up and the camera)
  inlier_deg: 8.0           # a patch is horizontal / vertical within this
  min_horizontal_patches: 10
  min_vertical_patches: 5   # fewer (one plane alone): trusted only within ...
  lone_plane_max_tilt_deg: 30.0   # ... this of camera +y (a wall seen pitched up looks the same)
  max_rival_ratio: 0.8      # another orientation scoring this close: not trusted
  systematic_deg: 1.0       # added to the statistical 1-sigma angle (planes bent by the sensor)
  max_std_deg: 3.0          # above: not trusted; camera +y assumed and no direction reported
  disagree_warn_deg: 20.0   # a given gravity this far from a trusted scene estimate: warning
  check_given: true         # look at the scene for a given gravity too (costs the estimate)
