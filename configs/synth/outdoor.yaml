# Outdoor staircases: open sky, sun and cast shadows, asphalt / concrete / grass ground, foliage
# and clutter that may occlude the steps. Ranges are [low, high].
scene: outdoor
direction: [up, down]
rise_m: [0.13, 0.20]
run_m: [0.23, 0.35]
width_m: [0.8, 3.0]
steps: [3, 15]
lip_probability: 0.3
lip_m: [0.01, 0.03]
landing_m: [1.0, 3.0]
distance_m: [1.0, 5.0]
lateral_m: [-1.0, 1.0]
yaw_deg: [-25, 25]
side_walls_probability: 0.4
railing_probability: 0.5
boxes: [0, 2]
posts: [0, 2]
person_probability: 0.2
foliage: [0, 4]
stair_materials: [concrete, stone, wood, metal]
dirt: [0.2, 1.0]
sun_probability: 0.8
sun_elevation_deg: [20, 70]
ambient: [0.25, 0.5]
exposure: [0.4, 2.0]
camera_height_m: 0.7
pitch_deg: [0, 15]
roll_deg: [-3, 3]
intrinsics: {fx: 382.0, fy: 382.0, cx: 320.0, cy: 240.0, width: 640, height: 480}
sensor:
  max_range_m: 8.0
