# stairloc pipeline config, every field resolved from pipeline.yaml
depth:
  window_px: 5
  min_offset_px: 2
  min_range_m: 0.1
  max_range_m: 10.0
  min_side_valid: 3
  jump_abs_m: 0.04
  jump_rel: 0.03
  noise_z2: 0.0022
  noise_from_frame: false
  snap_px: 0
  stop_at_jump: false
  surface_band_px:
  - 0
  - 0
lines:
  backend: lsd
  min_length_px: 15.0
  merge: true
  merge_angle_deg: 2.0
  merge_distance_px: 2.0
  merge_gap_px: 25.0
  mlsd:
    score_threshold: 0.1
    length_threshold: 20.0
    top_k: 200
    input_size: 512
    min_input_size: 256
  depth_edges:
    mode: fallback
    window_px: 7
    min_support: 0.5
    min_contrast: 0.4
    contrast_offset_px: 3.0
    max_side_px: 320
    snap_px: 6
    lsd_scale: 0.5
parallel:
  method: vanishing_point
  tolerance_deg: 3.0
  iterations: 500
  seed: 0
  max_hypotheses: 2
geometry:
  min_points_per_segment: 8
  min_depth_fraction: 0.3
  line_outlier_m: 0.03
  line_outlier_rel: 0.01
  max_tilt_deg: 12.0
  ground_angle_tolerance_deg: 6.0
  same_nosing_distance_m: 0.08
  same_nosing_height_m: 0.06
  min_nosings: 3
  rise_range_m:
  - 0.08
  - 0.25
  run_range_m:
  - 0.18
  - 0.45
  step_tolerance_m: 0.05
  step_tolerance_rel: 0.015
  direction_epsilon_m: 0.05
  brink_drop_min_m: 0.1
  brink_band_px:
  - 4
  - 24
  brink_min_fraction: 0.25
  brink_max_yaw_std_deg: 2.0
  ascending_floor_fraction: 0.5
  hidden_step_tolerance: 0.25
  max_hidden_steps: 3
  floor_from_depth: true
  endpoint_sigma_px: 1.5
  max_extension_m: 1.0
  extension_max_gap_px: 8
  extension_min_step_share: 0.5
  extension_behind_occluders: true
  brink_unseen_is_drop: true
  complete_max_steps: 20
  complete_min_support: 0.5
  min_nosing_overlap: 0.3
  max_see_through: 0.1
  see_through_tolerance_m: 0.08
  see_through_min_samples: 20
  see_through_riser_gaps: true
detector:
  conf_threshold: 0.28
  iou_threshold: 0.45
  roi_margin: 0.05
  whole_image_on_miss: false
  propose_on_refusal: true
  carry_frames: 5
  carry_margin: 0.15
brink:
  enabled: true
  step_px: 4
  floor_tolerance_m: 0.04
  max_distance_m: 6.0
  min_columns: 0.08
  line_tolerance_px: 12.0
  margin_px: 20
  max_hole: 2
  confirm_angle_deg: 10.0
  edge_from_depth: true
  edge_step_px: 2
  edge_beyond_px: 8
  edge_min_columns: 0.3
  edge_min_seen: 0.05
  edge_line_tolerance_px: 3.0
  edge_refine_px: 3
  edge_max_gap_m: 1.0
  edge_past_region: 1.0
rise:
  enabled: true
  column_step_px: 4
  row_gap_px: 2
  level_slope: 0.3
  min_tread_samples: 2
  min_tread_share: 0.25
  same_level_m: 0.04
  rise_tolerance_m: 0.035
  min_treads: 2
  min_riser_share: 0.3
  min_columns: 5
  max_column_gap: 8
  same_distance_m: 0.6
  above_share: 0.5
  max_distance_m: 6.0
  margin_px: 20
  confirm_rise_m: 0.04
gravity:
  from_scene: true
  patch_fraction: 0.025
  min_fill: 0.6
  max_residual: 0.02
  prior_cone_deg: 85.0
  inlier_deg: 8.0
  min_horizontal_patches: 10
  min_vertical_patches: 5
  lone_plane_max_tilt_deg: 30.0
  max_rival_ratio: 0.8
  systematic_deg: 1.0
  max_std_deg: 3.0
  disagree_warn_deg: 20.0
  check_given: true
