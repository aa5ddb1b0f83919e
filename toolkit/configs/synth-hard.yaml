# grasptk synth --config configs/synth-hard.yaml: the hard classes of real Cornell scenes beyond
# its sample (toolkit/synth/config.py HARD_CATEGORIES): tall printed boxes seen in perspective,
# pale / clear / thin objects close to the table's colour, non-convex objects with straps and
# handles, spring clips. Everything not set here is the default (configs/synth.yaml).
objects:
  category_weights:
    tall box: 1.0
    toothbrush: 1.0
    white tube: 1.0
    clear glass: 1.0
    hairbrush: 1.0
    goggles: 1.0
    strap camera: 1.0
    clip: 1.0
