# grasptk plan --planner cutting_plane --config configs/plan/cutting_plane.yaml (--cloud FILE | --cornell ROOT)
# Cutting-plane planner (Zapata-Impata et al. 2017, Sec. 3). Metres and degrees. Gripper defaults: the
# paper's Barrett hand (tip width 25 mm, maximum aperture 335 mm). See toolkit/planners/cutting_plane.py.
segment:
  min_z_m: 0.05
  max_z_m: 2.5
  table: auto
  plane_threshold_m: 0.008
  plane_iterations: 300
  plane_voxel_m: 0.005
  table_min_fraction: 0.1
  table_area_ratio: 2.0
  min_height_m: 0.008
  max_height_m: 0.6
  cluster_tolerance_m: 0.015
  cluster_voxel_m: 0.004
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
  max_z_m: 2.5
  table: require
  plane_threshold_m: 0.012
  plane_iterations: 300
  plane_voxel_m: 0.005
  table_min_fraction: 0.1
  table_area_ratio: 2.0
  min_height_m: 0.008
  max_height_m: 0.6
  cluster_tolerance_m: 0.015
  cluster_voxel_m: 0.004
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
scene_pick: central
scene_max_objects: 1
gripper:
  min_width_m: 0.025
  max_width_m: 0.335
  clearance_m: 0.0
  jaw_size_m: 0.025
  slab_m: 0.006
max_grasps: 5
plane_band_m: 0.01
parallel_tolerance_deg: 30.0
sphere_factor: 2.0
thin_factor: 0.9
voxel_factor: 0.5
normal_radius_m: 0.03
max_normal_neighbours: 200
w1: 1.0
w2: 1.0
min_contact_height_m: 0.01
same_surface_cos: 0.25
