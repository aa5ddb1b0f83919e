# grconvnet planner (a grasp network alone); keys = GRConvNetConfig fields.
# grasptk plan --planner grconvnet --cornell ROOT --set source=model:RUN_DIR --set protocol=crop --out p.jsonl
source: ""                  # model:PATH, a grasp-network run, bundle or imported run (required)
protocol: crop              # crop: GT-centred window (reference protocol) | full: 224 px tiling
width_scale_px: null        # decoding width scale; null = the model's (imported GR-ConvNet: 150; trained with 112)
top_k: 5
conf: null                  # extra minimum peak quality; null = the decoding's own threshold only
min_distance_px: null       # full: cross-window suppression radius; null = the decoding's
