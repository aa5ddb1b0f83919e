# grasptk convert objects: household boxes. Segmentation as in edges.yaml (defaults apply to
# anything not set here); class_map '' = datasets/household.yaml.
class_map: ""
segment:
  sources: [background, depth, cloud, rgb]
  fuse_rgb: true
split:
  val_fraction: 0.1
  test_fraction: 0.1
  seed: 0
images: link
