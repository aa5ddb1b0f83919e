# Recipe step 2 of 2 for the grasp network: fine-tune on a real Cornell root from the synthetic
# pre-training (grasp-network-synth-pretrain.yaml); same layers (init checks them). Without init:
# the from-scratch "real only" route. Augmentation for real images: colour, blur, noise, small rotations.
#   grasptk split ROOT --out split.json
#   grasptk train train/grasp-network-finetune --set data=ROOT --set split=split.json --set fold=0
# GPU: --set device=0 --set batch=32 --set epochs=60 (and imgsz/channels as pre-trained).
task: grasp-network
data: ../shared/data/cornell-sample
split: null                           # a split file (grasptk split); null = seeded image-wise 5-fold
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
init: training/grasp-network-synth-pretrain   # run folder or .pt; null = from scratch
model: null
name: grasp-network-finetune
project: training
epochs: 8                             # the CPU recipe's value (README: recipe timings)
time: null
patience: 0
batch: 8
lr0: 0.0005                           # half the pre-training rate
weight_decay: 0.0
device: auto
seed: 0
workers: 0
augment:
  degrees: 15.0                      # small rotations
  translate: 0.1
  scale: 0.15
  fliplr: 0.5
  flipud: 0.0
  albumentations:
    - {name: RandomBrightnessContrast, p: 0.4, brightness_limit: [-0.2, 0.2], contrast_limit: [-0.2, 0.2]}
    - {name: HueSaturationValue, p: 0.2, hue_shift_limit: [-8, 8], sat_shift_limit: [-20, 20], val_shift_limit: [-10, 10]}
    - {name: GaussianBlur, p: 0.1, blur_limit: [3, 5]}
    - {name: GaussNoise, p: 0.2, std_range: [0.01, 0.05]}
