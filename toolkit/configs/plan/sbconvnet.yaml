# sbconvnet planner (SB-ConvNet post-processing, Sec. III-IV); keys = SBConvNetConfig fields.
# grasptk plan --planner sbconvnet --cornell ROOT --config configs/plan/sbconvnet.yaml --out p.jsonl
source: geometric           # geometric (minor axis through the centroid) | model:PATH
detector: null              # household detector seeding GrabCut: PATH or detector:PATH
conf: 0.25
base_top_k: 5               # base rectangles calibrated per scene (model source)
segmentation: grabcut       # grabcut (the paper) | scene (toolkit.segment mask)
extent: outer               # extreme points: outer (whole line) | run (stretch through the centre)
grabcut_iters: 3
grabcut_expand: 2.0         # seed square = expand * max(w, h) of the base rectangle
grabcut_margin_px: 20
hand: three_finger          # three_finger (SDH: 1 fixed + 2 pivoting fingers) | parallel
k0_px: 20.0                 # eq. 1: k_u = k_v = k0 - (Z_c / Z_0 - 1)
z0_mm: 600.0
camera_distance_mm: 700.0   # Z_c
finger_room_px: null        # y tuning room per side (null = k_v)
max_shift_px: 30.0
pivot_step_deg: 10.0        # pivot search 0..90 deg in 10 deg steps (eqs. 2-3)
pivot_max_deg: 90.0
normal_half_window: 4
margin_px: 10.0
jaw_px: 20.0
lateral_threshold_px: 50.0  # Table I
power_threshold_px: 100.0   # no-depth rule: extent across the grasp axis > this -> power
power_height_m: 0.10        # with depth: object height > this -> power
min_mask_area_px: 50.0
