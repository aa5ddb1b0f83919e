# Recipe step 2 of 2 for the household object detector: fine-tune on real converted labels, starting from the
# synthetic pre-training (household-detect-synth-pretrain.yaml). Without `init` this is the from-scratch
# "real only" route of the demo's comparison (same epochs and augmentation).
#   grasptk convert objects --cornell ROOT --split split.json --fold 0 --out datasets/objects
#   grasptk train train/household-detect-finetune              # -> training/household-detect-finetune/
# Augmentation suited to real camera images: colour, blur, sensor noise, JPEG, small rotations.
# GPU: --set device=0 --set batch=32 --set epochs=60 --set imgsz=640.
task: detect
data: datasets/objects/data.yaml
model: yolo11n.yaml          # the architecture; the weights come from init
init: training/household-detect-synth-pretrain   # a run folder (weights/best.pt) or a .pt; null = from scratch
name: household-detect-finetune
project: training
epochs: 8                        # the CPU recipe's value (README: recipe timings)
imgsz: 256
batch: 8
nbs: 16
device: auto
seed: 0
workers: 0
patience: 20
lr0: 0.005                       # half Ultralytics' default: start from the pre-trained weights, not over them
warmup_epochs: 1.0
augment:
  degrees: 0.0                   # axis-aligned boxes: rotation would loosen them
  translate: 0.1
  scale: 0.2
  fliplr: 0.5
  flipud: 0.0
  mosaic: 0.5
  close_mosaic: 2
  hsv_h: 0.015
  hsv_s: 0.5
  hsv_v: 0.3
  albumentations:
    - {name: RandomBrightnessContrast, p: 0.4, brightness_limit: [-0.2, 0.2], contrast_limit: [-0.2, 0.2]}
    - {name: HueSaturationValue, p: 0.2, hue_shift_limit: [-8, 8], sat_shift_limit: [-20, 20], val_shift_limit: [-10, 10]}
    - {name: GaussianBlur, p: 0.1, blur_limit: [3, 5]}
    - {name: MotionBlur, p: 0.05, blur_limit: [3, 5]}
    - {name: GaussNoise, p: 0.2, std_range: [0.01, 0.05]}
    - {name: ImageCompression, p: 0.1, quality_range: [70, 95]}
