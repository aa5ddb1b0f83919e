# grasptk synth: every tunable of the synthetic Cornell-layout generator (toolkit/synth/config.py).
# Use: grasptk synth --out data/synth --config configs/synth.yaml [--set noise.rgb_sigma=4]
# Run options may be given here too: out, scenes (100), seed (0), workers (1), preview (false).
# Ranges are [low, high] (uniform); lengths in metres, angles in degrees, *_px in pixels,
# colours/albedos in [0, 1]. objects.categories maps each category to its shape class and size
# ranges (the defaults, repeated here so they can be edited); category_weights is the shape mix.
camera:
  width_px: 640
  height_px: 480
  focal_px: [570.0, 600.0]
  distance_m: [0.68, 0.8]
  tilt_deg: [4.0, 14.0]
  roll_deg: [-6.0, 6.0]
  principal_jitter_px: 4.0
table:
  size_x_m: [0.72, 0.9]
  size_y_m: [0.55, 0.7]
  offset_m: [0.06, 0.05]
  thickness_m: 0.012
  table_albedo: [0.9, 0.97]
  table_tint: 0.03
  floor_albedo: [0.22, 0.42]
  floor_texture: 0.25
  light_elevation_deg: [55.0, 80.0]
  exposure: [1.0, 1.0]  # the camera's gain per session (1: as lit)
  illuminant_tint: 0.0  # per-channel jitter of the light's colour (0: white light)
  ambient: 0.42
  diffuse: 0.62
  specular: 0.18
  shininess: 30.0
  shadow_strength: 0.28
  shadow_blur_px: 5.0
  vignetting: 0.18
  placement_m: [0.09, 0.06]
  image_margin_px: 30
  scenes_per_background: 5
noise:
  rgb_sigma: 2.5
  rgb_blur_px: 0.7
  depth_sigma_m: 0.0012
  depth_sigma_quad: 0.0019
  edge_hole_prob: 0.45
  shadow_band_px: 4
  shadow_band_prob: 0.8
  dropout_prob: 0.002
objects:
  category_weights:
    remote: 1.0
    phone: 1.0
    book: 1.0
    marker: 1.0
    can: 1.0
    cup: 1.0
    bottle: 1.0
    ball: 1.0
    mug: 1.0
    tape: 1.0
    triangle block: 1.0
    bracket: 1.0
    soap: 1.0
    pen: 1.0
    spoon: 1.0
    toy block: 1.0
    toy star: 1.0
    sponge: 1.0
  categories:
    remote: {shape: box, length_m: [0.14, 0.2], width_m: [0.04, 0.055], height_m: [0.018, 0.026]}
    phone: {shape: box, length_m: [0.11, 0.15], width_m: [0.055, 0.075], height_m: [0.008, 0.012]}
    book: {shape: box, length_m: [0.12, 0.17], width_m: [0.06, 0.085], height_m: [0.015, 0.03]}
    marker: {shape: cylinder_lying, radius_m: [0.008, 0.011], length_m: [0.11, 0.14]}
    can: {shape: cylinder_lying, radius_m: [0.026, 0.033], length_m: [0.09, 0.12]}
    cup: {shape: cylinder_standing, radius_m: [0.03, 0.04], height_m: [0.07, 0.1]}
    bottle: {shape: bottle, radius_m: [0.024, 0.034], height_m: [0.14, 0.2]}
    ball: {shape: sphere, radius_m: [0.026, 0.04]}
    mug: {shape: mug, radius_m: [0.034, 0.044], height_m: [0.08, 0.1], handle_radius_m: [0.022, 0.028], handle_thickness_m: [0.005, 0.008]}
    tape: {shape: ring, radius_m: [0.042, 0.055], wall_m: [0.011, 0.018], height_m: [0.02, 0.045]}
    triangle block: {shape: prism, radius_m: [0.035, 0.055], height_m: [0.02, 0.04]}
    bracket: {shape: l_shape, length_m: [0.08, 0.13], width_m: [0.02, 0.035], height_m: [0.01, 0.03]}
    soap: {shape: ellipse, length_m: [0.08, 0.11], width_m: [0.05, 0.07], height_m: [0.02, 0.035]}
    pen: {shape: stick, length_m: [0.12, 0.15], radius_m: [0.0045, 0.0065]}
    spoon: {shape: spoon, length_m: [0.13, 0.17], width_m: [0.01, 0.014], bowl_m: [0.035, 0.045], height_m: [0.005, 0.008]}
    toy block: {shape: convex_polygon, radius_m: [0.03, 0.048], height_m: [0.015, 0.04]}
    toy star: {shape: nonconvex_polygon, radius_m: [0.035, 0.055], height_m: [0.012, 0.03]}
    sponge: {shape: rounded_rect, length_m: [0.09, 0.12], width_m: [0.05, 0.07], height_m: [0.02, 0.04], corner_radius_m: [0.008, 0.016]}
  scenes_per_object: 4
  size_scale: [0.92, 1.08]
  saturation: [0.25, 0.9]
  value: [0.12, 0.85]
  pattern_weights: {plain: 0.4, label: 0.25, stripes: 0.15, two_tone: 0.2}
grasps:
  max_opening_m: 0.1
  margin_frac: [0.15, 0.35]
  margin_min_px: 4.0
  jaw_ratio: [0.3, 0.5]
  jaw_min_m: 0.018           # never a smaller jaw (Cornell draws jaws about the gripper's size)
  parallel_tol_deg: 12.0
  positives_per_scene: [3, 8]
  variant_angle_deg: 10.0
  max_negatives: 4
truth:
  min_edge_px: 16.0        # = convert edges min_edge_len_px: the labeller and the truth share the definition
  sharp_corner_deg: 25.0
  curved_corner_max_deg: 135.0
  chord_px: 4.0
  corner_merge_px: 6.0     # sharp vertices joined by a shorter side (a bevel) are one corner
output:
  cloud_decimals: 3
  cloud_floor: false
  write_clouds: true
  rect_decimals: 2
  crlf: true
  scenes_per_folder: 100
  first_number: 100
  preview_scenes: 12
