# grasptk synth --config configs/synth-lighting.yaml: the default classes in rooms lit unlike
# the Cornell sample's (toolkit/synth/config.py TableConfig.exposure / illuminant_tint): a
# session's camera gain between 0.55 and 1.05 (a dim room to a slightly bright one) and the
# light's colour off white by up to 12 % per channel (a warm or cool cast the camera's white
# balance left in). The sample's table reads L* 83-88 with chroma about 5; here it reads about
# L* 60-95 with chroma up to about 20. Everything not set here is the default
# (configs/synth.yaml). Combine with the hard classes: --config configs/synth-hard.yaml
# --set table.exposure=[0.55,1.05] --set table.illuminant_tint=0.12.
table:
  exposure: [0.55, 1.05]
  illuminant_tint: 0.12
