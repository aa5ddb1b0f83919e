# Generative residual grasp network (GR-ConvNet family, toolkit/models/grasp_network/network.py): per-pixel
# grasp quality, cos 2theta, sin 2theta and opening-width maps, decoded to ranked grasps.
# Trained directly on a Cornell root (no label conversion); the Cornell metric (exact IoU, top-1)
# on the validation part picks best.pt; the test part is scored once after training.
#   grasptk train configs/train/grasp-network.yaml --set data=../shared/data/cornell-sample
task: grasp-network
data: ../shared/data/cornell-sample   # a Cornell root (folders 01..10 or flat)
split: null                           # a split file from `grasptk split`; null = seeded image-wise 5-fold
fold: 0
folds: 5                              # folds of the fallback split
val_fraction: 0.1                     # its validation share of each fold's non-test images
input: rgbd                           # rgb | depth | rgbd (depth first, then r, g, b)
protocol: crop                        # crop: 224 px reference crop centred on the GT | full: whole image
crop_size: 224
imgsz: 160                            # network input side (multiple of 4); the crop is resized to it
channels: 16                          # base width c: encoder c, 2c, 4c; small enough for CPU
residual_blocks: 3
dropout: 0.0
arch: toolkit                         # toolkit | grconvnet3 (the published GR-ConvNet layers)
max_width_px: 150.0                   # width targets: opening / 150 input px (the published weights: 112)
preprocess: toolkit                   # toolkit | reference (the published pipeline's crop and normalisation)
decoding: toolkit                     # toolkit | reference (the published post-processing)
width_scale_px: null                  # decoding's width scale; null = max_width_px
init: null                            # start from another run's weights: RUN_DIR (its weights/best.pt) or a .pt
model: null                           # the older name of init
name: grasp-network
project: training
epochs: 30
time: null                            # optional budget in hours (stops after the epoch that exceeds it)
patience: 0                           # 0 = no early stopping
batch: 8
lr0: 0.001                            # Adam
weight_decay: 0.0
device: auto                          # cuda if available, else cpu
seed: 0
workers: 0                            # 0 keeps CPU runs deterministic and light
augment:                              # training samples only; never validation or test
  degrees: 180.0                      # image and rectangles rotated together
  translate: 0.1
  scale: 0.25                         # zoom factor in [0.75, 1.25]
  fliplr: 0.5
  flipud: 0.0
  albumentations:
    - {name: RandomBrightnessContrast, p: 0.3, brightness_limit: [-0.2, 0.2], contrast_limit: [-0.2, 0.2]}
    - {name: HueSaturationValue, p: 0.2, hue_shift_limit: [-10, 10], sat_shift_limit: [-20, 20], val_shift_limit: [-10, 10]}
