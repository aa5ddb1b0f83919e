# Options of `grasptk eval` (any of them can also be given as flags or --set key=value).
iou: exact              # exact (polygon) | raster (reference pixel-filled IoU)
protocol: full          # full image | crop (the reference 224 px crop around the ground truth)
top_k: 1                # also report any-of-top-k
iou_threshold: 0.25     # success needs IoU strictly greater than this
angle_threshold_deg: 30 # ... and an angle difference (modulo 180 deg) of at most this
crop_size_px: 224       # crop protocol window
part: test              # with --split: which part of the fold is scored
