# Grasp-rectangle detector: YOLO-OBB with classes grasp (closing along the long side) and
# grasp_short (closing along the short side), see toolkit.labels.grasps. After training the
# Cornell metric is computed on the validation images (metrics.json -> cornell).
# Dataset: `grasptk convert` writes datasets/grasps/.
task: obb
data: datasets/grasps/data.yaml
model: yolo11n-obb.yaml
name: grasps-obb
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
  degrees: 180.0                 # a rotated grasp stays a grasp (the class rule is rotation-invariant)
  translate: 0.1
  scale: 0.2
  fliplr: 0.5
  flipud: 0.5
  mosaic: 0.5
  close_mosaic: 5
  albumentations:
    - {name: RandomBrightnessContrast, p: 0.3, brightness_limit: [-0.2, 0.2], contrast_limit: [-0.2, 0.2]}
    - {name: HueSaturationValue, p: 0.2, hue_shift_limit: [-10, 10], sat_shift_limit: [-20, 20], val_shift_limit: [-10, 10]}
cornell:
  enabled: auto                  # on for grasp models
  conf: 0.001                    # the top-1 grasp is scored, so keep low-confidence boxes
