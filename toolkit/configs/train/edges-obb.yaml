# Edge/corner feature detector (features planner): YOLO-OBB from scratch, small CPU settings.
# Dataset: `grasptk convert` writes datasets/edges/ (data.yaml with an absolute path).
# Run: grasptk train configs/train/edges-obb.yaml [--set epochs=50 --set device=0]
task: obb
data: datasets/edges/data.yaml
model: yolo11n-obb.yaml          # from scratch (no download); or a local .pt to fine-tune
name: edges-obb                  # run folder: training/edges-obb/
project: training
epochs: 20
imgsz: 320
batch: 8
nbs: 16                          # nominal batch for gradient accumulation: small data -> more optimizer steps
device: auto                     # CUDA device 0 when available, else cpu
seed: 0
workers: 2
patience: 20
augment:
  degrees: 180.0                 # edges and corners have no preferred orientation
  translate: 0.1
  scale: 0.3
  fliplr: 0.5
  flipud: 0.5
  mosaic: 1.0
  close_mosaic: 5
  albumentations:                # pixel-level only: boxes are left to Ultralytics' own geometry
    - {name: RandomBrightnessContrast, p: 0.3, brightness_limit: [-0.2, 0.2], contrast_limit: [-0.2, 0.2]}
    - {name: GaussNoise, p: 0.1}
    - {name: Blur, p: 0.05, blur_limit: [3, 5]}
