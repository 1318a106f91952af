# Indoor staircases: walls, ceiling, tiles or wood floors, railings; D455 at 0.7 m (a legged
# robot's camera). Ranges are [low, high]; see stairloc/data/synth/scene.py for every field.
scene: indoor
direction: [up, down]
rise_m: [0.13, 0.20]
run_m: [0.23, 0.35]
width_m: [0.8, 3.0]
steps: [3, 15]
lip_probability: 0.4
lip_m: [0.01, 0.03]
landing_m: [0.8, 2.0]
distance_m: [1.0, 5.0]
lateral_m: [-1.0, 1.0]
yaw_deg: [-25, 25]
side_walls_probability: 0.7
railing_probability: 0.6
boxes: [0, 2]
posts: [0, 1]
person_probability: 0.15
foliage: [0, 0]
stair_materials: [concrete, wood, stone, carpet, metal]
floor_materials: [tiles, concrete, wood]
wall_materials: [plaster, concrete]
dirt: [0.0, 0.6]
sun_probability: 0.3          # a window; otherwise lamps (soft light from above)
ambient: [0.3, 0.6]
exposure: [0.5, 1.8]
camera_height_m: 0.7
pitch_deg: [0, 15]
roll_deg: [-3, 3]
intrinsics: {fx: 382.0, fy: 382.0, cx: 320.0, cy: 240.0, width: 640, height: 480}
sensor:
  baseline_m: 0.095
  disparity_noise_px: 0.08
  max_range_m: 8.0
