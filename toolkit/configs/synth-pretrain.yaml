# grasptk synth --config configs/synth-pretrain.yaml: the synthetic pre-training scenes of the
# learned-routes recipe (configs/train/*-synth-pretrain.yaml, grasptk demo --data ROOT): every
# default category (configs/synth.yaml) and every hard class of real Cornell beyond its sample
# (configs/synth-hard.yaml: tall printed boxes in perspective, pale / clear / thin objects, straps,
# handles and clips), all weighted alike, so the models see the classes the sample lacks. A category mix,
# not tuned. Everything not set here is the default.
objects:
  category_weights:
    remote: 1.0
    phone: 1.0
    book: 1.0
    marker: 1.0
    can: 1.0
    cup: 1.0
    bottle: 1.0
    ball: 1.0
    mug: 1.0
    tape: 1.0
    triangle block: 1.0
    bracket: 1.0
    soap: 1.0
    pen: 1.0
    spoon: 1.0
    toy block: 1.0
    toy star: 1.0
    sponge: 1.0
    tall box: 1.0
    toothbrush: 1.0
    white tube: 1.0
    clear glass: 1.0
    hairbrush: 1.0
    goggles: 1.0
    strap camera: 1.0
    clip: 1.0
