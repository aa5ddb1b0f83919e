# Household object detector (boxes for GrabCut in the sbconvnet planner): YOLO detect.
# Dataset: `grasptk convert` writes datasets/objects/ (class map in datasets/).
task: detect
data: datasets/objects/data.yaml
model: yolo11n.yaml
name: household-detect
project: training
epochs: 20
imgsz: 320
batch: 8
nbs: 16                          # nominal batch for gradient accumulation: small data -> more optimizer steps
device: auto
seed: 0
workers: 2
patience: 20
augment:
  degrees: 0.0                   # axis-aligned boxes: rotation would loosen them
  translate: 0.1
  scale: 0.5
  fliplr: 0.5
  mosaic: 1.0
  close_mosaic: 5
  albumentations:
    - {name: RandomBrightnessContrast, p: 0.3, brightness_limit: [-0.2, 0.2], contrast_limit: [-0.2, 0.2]}
    - {name: CLAHE, p: 0.05}
