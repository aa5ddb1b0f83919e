# Recipe step 2 of 2 for the household object detector: fine-tune on real converted labels, starting from the
# synthetic pre-training (household-detect-synth-pretrain.yaml). Without `init` this is the from-scratch
# "real only" route of the demo's comparison (same epochs and augmentation; the demo then trains
# every layer with Ultralytics' from-scratch optimiser settings: toolkit/demo_routes.py FROM_SCRATCH).
#   grasptk convert objects --cornell ROOT --split split.json --fold 0 --out datasets/objects
#   grasptk train train/household-detect-finetune              # -> training/household-detect-finetune/
# Augmentation suited to real camera images: colour, blur, sensor noise, JPEG, small rotations.
# GPU: --set device=0 --set batch=16 --set epochs=60 --set imgsz=640.
task: detect
data: datasets/objects/data.yaml
model: yolo11n.yaml          # the architecture; the weights come from init
init: training/household-detect-synth-pretrain   # a run folder (weights/best.pt) or a .pt; null = from scratch
name: household-detect-finetune
project: training
epochs: 20                       # the CPU recipe's value (README: recipe timings)
imgsz: 320
batch: 8
nbs: 16
device: auto
seed: 0
workers: 0
patience: 20
optimizer: AdamW                 # named, so that lr0 holds (optimizer: auto ignores lr0)
lr0: 0.0001                      # with freeze 10: fold 0's val part, mAP50 0.52 -> 0.58 (lr0 5e-4 unfrozen: 0.36-0.42)
warmup_epochs: 0.0               # none: Ultralytics' warm-up lasts >= 100 iterations (50 epochs of 15 scenes) and
                                 # starts the biases' learning rate at 0.1, which wipes the pre-training out
freeze: 10                       # the backbone (layers 0-9) keeps its synthetic features; neck and head adapt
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
