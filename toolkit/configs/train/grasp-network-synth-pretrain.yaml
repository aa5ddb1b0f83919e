# Recipe step 1 of 2 for the grasp network (sbconvnet's model source): pre-train on synthetic scenes,
# full-image protocol (a planner has no ground truth to centre a crop on), RGB-D. Step 2:
# grasp-network-finetune.yaml. Trained directly on the Cornell-layout root (no label conversion).
#   grasptk synth --out datasets/synth/scenes --scenes 120
#   grasptk train train/grasp-network-synth-pretrain    # -> training/grasp-network-synth-pretrain/
# GPU: --set device=0 --set batch=32 --set epochs=100 --set imgsz=320 --set channels=32.
task: grasp-network
data: datasets/synth/scenes
split: null                           # null: seeded image-wise 5-fold; fold 0's train/val parts
fold: 0
folds: 5
val_fraction: 0.1
input: rgbd
protocol: full
crop_size: 224
imgsz: 160
channels: 16
residual_blocks: 3
dropout: 0.0
arch: toolkit
max_width_px: 150.0
preprocess: toolkit
decoding: toolkit
width_scale_px: null
init: null
model: null
name: grasp-network-synth-pretrain
project: training
epochs: 10                            # the CPU recipe's value (README: recipe timings)
time: null
patience: 0
batch: 8
lr0: 0.001
weight_decay: 0.0
device: auto
seed: 0
workers: 0
augment:
  degrees: 180.0
  translate: 0.1
  scale: 0.25
  fliplr: 0.5
  flipud: 0.0
  albumentations:                     # synthetic colours are not the camera's
    - {name: RandomBrightnessContrast, p: 0.5, brightness_limit: [-0.3, 0.3], contrast_limit: [-0.3, 0.3]}
    - {name: HueSaturationValue, p: 0.4, hue_shift_limit: [-20, 20], sat_shift_limit: [-40, 40], val_shift_limit: [-20, 20]}
    - {name: GaussianBlur, p: 0.2, blur_limit: [3, 5]}
    - {name: GaussNoise, p: 0.3, std_range: [0.02, 0.08]}
