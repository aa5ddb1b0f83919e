# Search space for `grasptk tune` on the OBB configs (configs/train/*-obb.yaml):
#   grasptk tune configs/train/grasps-obb.yaml --space configs/tune/obb-space.yaml --samples 8
# One entry per Ultralytics train argument: {uniform|loguniform: [lo, hi]}, {randint: [lo, hi)},
# {quniform: [lo, hi, step]}, {choice: [a, b, ...]}, or a plain value fixed for every trial.
# A starting range around Ultralytics' defaults, not tuned on any data.
lr0: {loguniform: [1.0e-4, 2.0e-2]}
lrf: {uniform: [0.01, 0.5]}
momentum: {uniform: [0.8, 0.98]}
weight_decay: {loguniform: [1.0e-5, 1.0e-3]}
warmup_epochs: {uniform: [0.0, 3.0]}
box: {uniform: [4.0, 12.0]}
cls: {uniform: [0.2, 1.5]}
scale: {uniform: [0.1, 0.5]}
translate: {uniform: [0.0, 0.2]}
