# grasptk convert grasps: cpos rectangles -> OBB labels (rule in toolkit/labels/grasps.py).
# No segmentation is needed; only the split and image handling apply.
split:
  val_fraction: 0.1
  test_fraction: 0.1
  seed: 0
images: link
