# features planner (feature-detection-grasping paper, Alg. 1-3); keys = FeaturesConfig fields.
# grasptk plan --planner features --cornell ROOT --config configs/plan/features.yaml --out p.jsonl
source: labeller            # labeller (geometric edges/corners from the mask) | model:PATH
conf: null                  # model sources' confidence threshold; null: the model's validated one (its F1 peak), else 0.25
edge_class: edge
corner_class: corner
# gripper and camera (eq. 9: d_max = m * f / d px; eq. 15: pixels -> cm)
gripper_max_opening_m: 0.10 # m: the paper's gripper opens 10 cm
focal_px: null              # f in px; null: the scene's camera, else Cornell's assumed 580 px at 640 wide (datasets/CAMERA.md)
camera_distance_m: 0.70     # d: camera to table
# parallel-edge search (eqs. 7-8): moving threshold 10 -> 45 deg, alignment >= 60 deg
angle_start_deg: 10.0
angle_step_deg: 5.0
angle_max_deg: 45.0
align_min_deg: 60.0
align_on: centres           # eqs. 8-9 on: centres (the paper: line joining edge centres) | contacts
small_area_px: 3000.0       # "small A" of the single-edge stick case
rotation_step_deg: 5.0      # rotational search step
rotational_fallback: true   # rotational search when every edge branch fails
concave_ratio: 0.3          # shapely.concave_hull ratio for the abstract shape
area_ratio_ok: [0.4, 1.2]   # A_e / A_g range for "features represent the object"
centroid_offset_ok: 0.25    # and centroid offset <= this * sqrt(A_g)
unrepresentative: labeller  # a model's poor features: labeller (its features of the mask) | rotational | edges (object-wise CV)
exceeds_reach_score: 0.01   # no chord fits: Alg. 3's shortest chord, flagged exceeds_reach, score x this
flat_parts: false           # drop flat appendages first (a strap lying on the table): off, object-wise CV (sbconvnet has it on)
top_face: true              # tall objects: plan on the top face (depth needed)
tall_min_m: 0.05            # tall above this height
top_band_frac: 0.1          # top face = height within this share of the top (>= 8 mm)
open_tops: true             # an open cup's or glass's rim is its top face
face_obstacles: true        # ... and the whole outline's edges and corners off the face (a mug's handle) block the rotational search's jaws
appendage_obstacles: true   # ... and so do the appendages beyond the body under the face, found in the mask (common.appendages_mask)
jaws_on_object_max: 0.1     # every chord through the centroid sets a jaw on the object (goggles' bridge): chords through each half's thick core's centroid (1: off)
min_width_frac: 0.25        # edge pairs closer than this share of the thickest part are on a strap or cord: no candidate (0: off; sbconvnet's value)
margin_px: null             # opening = contact distance + margin, px (null: margin_m at the object's distance)
jaw_px: null                # jaw size (rectangle height), px (null: jaw_m at the object's distance)
max_grasps: 5
min_mask_area_px: 50.0
square_max_deg: 30.0        # edge branches: contacts turned (<= this) to the shortest chord through their midpoint
square_rotational: false    # ... and the rotational search's chords
jaw_m: 0.024                # gripper jaw (finger) width, metres -> px at the object's distance (object-wise CV; over 1-px mask changes 28 mm wins 4 training folds and ties their held-out ones)
margin_m: 0.008             # clearance added to the contact distance, metres -> px likewise (object-wise CV, also over 1-px mask changes)
opening_fits_gripper: true  # contacts at most d_max less the margin apart: the opening (contacts + margin) fits the gripper
distance_from_depth: true   # d (eqs. 9, 15) = camera_distance_m - object height from depth
