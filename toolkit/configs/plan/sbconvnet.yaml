# sbconvnet planner (SB-ConvNet post-processing, Sec. III-IV); keys = SBConvNetConfig fields.
# grasptk plan --planner sbconvnet --cornell ROOT --config configs/plan/sbconvnet.yaml --out p.jsonl
source: geometric           # geometric (training free, below) | model:PATH (the paper's route)
base: local_width           # geometric base: local_width (narrowest graspable part near the centre) | minor_axis
max_opening_px: null         # reach in px (null: max_opening_m at the object's distance, scene camera)
min_width_px: 6.0           # local-width base: narrower chords are not graspable
min_width_frac: 0.25        # ... nor chords under this share of the thickest part (straps, cords; 0.35 would refuse brush handles)
width_weight: 1.0           # narrowness vs nearness to the centre (object-wise CV: chosen on 5 of 5 folds)
parallel_tol: 0.25          # width change allowed over the jaw
flat_parts: true            # drop flat appendages first: a strap or cord lying on the table (depth needed)
top_face: true              # tall objects: plan on the top face (depth needed)
tall_min_m: 0.05            # tall above this height
top_band_frac: 0.1          # top face = height within this share of the top (>= 8 mm)
open_tops: true             # an open cup's rim as its top face (with appendages on: alone its base closed onto a mug's handle)
appendages: true            # on a top face, the base's jaws clear the parts beyond the body under it (a mug's handle): turned about its centre
detector: null              # household detector seeding GrabCut: PATH or detector:PATH
conf: null                  # model outputs' confidence threshold; null: each model's validated one (its F1 peak), else 0.25; 0: keep all
base_top_k: 5               # base rectangles calibrated per scene (model source)
model_check: true           # model rectangles off the segmented object or wider than the reach dropped; none left: the geometric base
geometric_candidate: true   # model source: the geometric base competes; all ranked by alignment cost (eqs. 2-3; object-wise CV)
model_margin_rad: 1.0       # ... a model rectangle's cost counts this much more: it must be squarer than the base by more (nested CV, fine-tuned models; 0 for strong models)
segmentation: auto          # grabcut (the paper) | scene (toolkit.segment mask) | auto (grabcut with a model or detector, else scene)
extent: outer               # extreme points: outer (whole line) | run (stretch through the centre)
grabcut_iters: 3
grabcut_expand: 2.0         # seed square = expand * max(w, h) of the base rectangle
grabcut_margin_px: 20
hand: three_finger          # three_finger (SDH: 1 fixed + 2 pivoting fingers) | parallel
k0_px: 20.0                 # eq. 1: k_u = k_v = k0 - (Z_c / Z_0 - 1)
z0_m: 0.60
camera_distance_m: 0.70     # camera to table; Z_c = this - object height (depth)
finger_room_px: null        # y tuning room per side (null = k_v)
max_shift_px: 30.0
pivot_step_deg: 10.0        # pivot search 0..90 deg in 10 deg steps (eqs. 2-3)
pivot_max_deg: 90.0
normal_half_window: 4
margin_m: 0.016             # calibrated rectangle's opening margin, metres -> px at the object's distance (object-wise CV: 5 of 5 folds; over 1-px mask changes 12 mm ties on 3)
jaw_m: 0.024                # its jaw size (height), the features planner's 24 mm jaw (object-wise CV: 4 of 5 folds)
margin_px: null             # the margin in px, overriding margin_m (null: from metres)
jaw_px: null                # the jaw in px, overriding jaw_m (null: from metres)
lateral_threshold_px: 50.0  # Table I
power_threshold_px: 100.0   # no-depth rule: extent across the grasp axis > this -> power
power_height_m: 0.10        # with depth: object height > this -> power
min_mask_area_px: 50.0
max_opening_m: 0.10          # hand's largest opening (the features paper's 10 cm gripper), metres -> px at the object's distance
