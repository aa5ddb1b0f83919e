# grasptk plan --planner primitives --config configs/plan/primitives.yaml (--cloud FILE | --cornell ROOT)
# Shape-primitive planner (Jain & Argall 2016, Sec. IV). Metres and degrees. These are the defaults;
# see toolkit/planners/primitives.py for what each key means.
cloud_segment:
  min_z_m: 0.05
  max_z_m: 1.0
  crop_depth_m: 0.6
  crop_near_percentile: 1.0
  table: auto
  plane_threshold_m: 0.008
  plane_iterations: 300
  plane_candidates: 4
  table_min_fraction: 0.1
  table_area_ratio: 2.0
  footprint_cell_m: 0.02
  max_object_extent_m: 0.6
  dominant_fraction: 0.5
  min_height_m: 0.008
  max_height_m: 0.6
  cluster_tolerance_m: 0.015
  cluster_voxel_m: 0.004
  split_tolerance_factor: 0.5
  split_min_share: 0.25
  min_cluster_points: 50
  max_cluster_points: 2000000
  outlier_radius_m: 0.01
  outlier_min_neighbors: 3
  smooth: false
  seed: 0
  table_model: plane
  quadric_bands_m:
  - 0.05
  - 0.02
  - 0.01
  ground_cell_m: 0.0
scene_segment:
  min_z_m: 0.05
  max_z_m: 1.0
  crop_depth_m: 0.6
  crop_near_percentile: 1.0
  table: require
  plane_threshold_m: 0.012
  plane_iterations: 300
  plane_candidates: 4
  table_min_fraction: 0.1
  table_area_ratio: 2.0
  footprint_cell_m: 0.02
  max_object_extent_m: 0.6
  dominant_fraction: 0.5
  min_height_m: 0.005
  max_height_m: 0.6
  cluster_tolerance_m: 0.015
  cluster_voxel_m: 0.004
  split_tolerance_factor: 0.0
  split_min_share: 0.25
  min_cluster_points: 50
  max_cluster_points: 60000
  outlier_radius_m: 0.01
  outlier_min_neighbors: 3
  smooth: false
  seed: 0
  table_model: quadric
  quadric_bands_m:
  - 0.05
  - 0.02
  - 0.01
  ground_cell_m: 0.02
scene_source: cloud
scene_camera: auto
scene_opening_scale: 1.6
scene_jaw: half_opening
scene_pick: central
scene_max_objects: 1
scene_objects: mask
scene_mask_noise_k: 3.0
scene_mask_min_height_m: 0.001
gripper:
  min_width_m: 0.0
  max_width_m: 0.335
  clearance_m: 0.005
  jaw_size_m: 0.02
  slab_m: 0.006
max_grasps: 8
classify:
  flat_threshold: 0.01
  sphere_max: 0.1
  cylinder_max: 0.4
  exclude_upper_quartile: true
  neighbourhood_scale: 0.7
  radius_min_m: 0.01
  radius_max_m: 0.05
  max_neighbours: 150
  smooth_k: 10
  sphere_vs_cylinder_margin: 0.1
  sphere_max_elongation: 1.6
  box_recheck_max_delta: 0.6
  cylinder_min_share: 0.55
  lying_max_radius_to_height: 1.0
fit:
  iterations: 200
  inlier_m: 0.004
  max_refine_points: 1500
  normal_k: 20
  seed: 0
box:
  remaining_fraction: 0.1
  plane_threshold_m: 0.005
  max_planes: 6
  min_plane_fraction: 0.03
  axis_tolerance_deg: 30.0
protrusion:
  min_offset_m: 0.006
  cluster_tolerance_m: 0.012
  min_points: 15
  min_fraction: 0.01
  axial_margin_m: 0.01
upright_max_angle_deg: 45.0
finger_depth_m: 0.02
pinch_window_m: 0.015
