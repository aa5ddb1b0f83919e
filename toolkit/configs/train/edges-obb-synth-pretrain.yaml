# Recipe step 1 of 2 for the edge/corner model (features planner): pre-train on synthetic scenes.
# Synthetic scenes are free (grasptk synth), so this runs once and every real fine-tuning starts
# from it (step 2: edges-obb-finetune.yaml). Strong augmentation: the synthetic renderer's colours,
# textures and noise are not the camera's, so the model must not lean on them.
#   grasptk synth --config configs/synth-pretrain.yaml --out datasets/synth/scenes --scenes 120
#   grasptk convert edges --cornell datasets/synth/scenes --out datasets/synth/edges
#   grasptk train train/edges-obb-synth-pretrain        # -> training/edges-obb-synth-pretrain/
# GPU: --set device=0 --set batch=32 --set epochs=100 --set imgsz=640 (and 2000+ synthetic scenes).
task: obb
data: datasets/synth/edges/data.yaml
model: yolo11n-obb.yaml          # from scratch (nothing is downloaded)
name: edges-obb-synth-pretrain
project: training
epochs: 40                       # the CPU recipe's value (README: recipe timings): at 10 nothing was learned yet
imgsz: 320
batch: 8
nbs: 16
device: auto
seed: 0
workers: 0
patience: 20
warmup_epochs: 1.0              # Ultralytics warms up for at least 100 iterations (about 7 epochs of 108 scenes)
augment:
  degrees: 180.0                 # edges and corners have no preferred orientation
  translate: 0.1
  scale: 0.3
  fliplr: 0.5
  flipud: 0.5
  mosaic: 1.0
  close_mosaic: 2
  hsv_h: 0.05                    # synthetic colours are not the camera's
  hsv_s: 0.7
  hsv_v: 0.5
  albumentations:                # pixel-level only: boxes follow Ultralytics' own geometry
    - {name: RandomBrightnessContrast, p: 0.5, brightness_limit: [-0.3, 0.3], contrast_limit: [-0.3, 0.3]}
    - {name: GaussianBlur, p: 0.2, blur_limit: [3, 5]}
    - {name: GaussNoise, p: 0.3, std_range: [0.02, 0.08]}
    - {name: ImageCompression, p: 0.2, quality_range: [60, 95]}
