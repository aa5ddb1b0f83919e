"""The generative residual grasp network (GR-ConvNet family): network variants, input windows,
map targets, decoding, training, export, prediction and the import of the published weights.

Modules: :mod:`.network` (the ``toolkit`` and ``grconvnet3`` architectures), :mod:`.window`
(input windows and preprocessing profiles), :mod:`.targets` (training maps), :mod:`.decoding`
(toolkit and reference decoding profiles), :mod:`.data` (scenes, samples, augmentation),
:mod:`.config` (run options), :mod:`.training` (:func:`train_run`), :mod:`.bundle` (checkpoints,
export bundles, predictors), :mod:`.legacy` (restricted unpickler for legacy torch pickles) and
:mod:`.importer` (``grasptk import grconvnet``). This package re-exports the public names.

The network sees one square ``imgsz`` input window of a scene and predicts per-pixel grasp maps.

**Input window** (both protocols are one affine map, :class:`InputWindow`, from original image
pixels to network-input pixels; augmentation composes into the same map):

* ``protocol: crop`` (the reference evaluation): a ``crop_size`` (224) px window centred on the
  mean of the rounded ground-truth corners (truncated; :func:`toolkit.metrics.reference_crop_centre`),
  clamped inside the image exactly as :func:`toolkit.metrics.crop_origins`, resized to ``imgsz``. At prediction time, where there is
  no ground truth, the window is centred on ``center_xy`` (default: the image centre).
* ``protocol: full``: the whole image scaled by ``imgsz / max(H, W)`` and centred (letterbox,
  zero padding after normalisation).

**Preprocessing** (``model.json`` records it; ``preprocess: toolkit``, the training default): RGB
``/255`` minus its mean over the window's valid pixels; depth (metres, NaN = hole) minus its mean
over valid pixels, clipped to ``[-1, 1]``; padding and holes are 0. Channels: ``rgb`` = r, g, b;
``depth`` = depth; ``rgbd`` = depth, r, g, b. ``preprocess: reference`` (imported weights) is the
published pipeline's crop and normalisation (:mod:`.window`); decoding profiles and the width
scale (150 at decoding vs 112 in training for the published weights) are in :mod:`.decoding`.

**Imported runs** (``grasptk import grconvnet FILE --out RUN_DIR``, :mod:`.importer`):
``weights/best.pt``, ``config.yaml`` and a ``model.json`` with the source's sha256, licence and
training facts; a run folder loads as a model (:func:`load_bundle`, :func:`toolkit.models.load`).

**Targets** (the GG-CNN/GR-ConvNet way): every positive rectangle, in input pixels, fills its
central third along the closing direction (full jaw size across it) with quality 1,
``cos 2theta``, ``sin 2theta`` and ``min(width / max_width_px, 1)``; later rectangles overwrite
earlier ones; a pixel belongs to a rectangle when its centre does.

**Augmentation** (training samples only, never validation or test): random rotation
(``degrees``), zoom (``scale``: magnification in ``[1 - scale, 1 + scale]``) and translation
(``translate``: fraction of ``imgsz``) applied to the image and the rectangles through the same
affine map, then the Albumentations transforms listed in ``albumentations`` on the RGB window.

**Runs** (``training/<name>/`` by default): ``weights/best.pt`` (highest validation Cornell
accuracy; ties keep the lower validation loss), ``weights/last.pt`` (with optimizer state, for
``resume``), ``config.yaml`` (resolved), ``metrics.json`` (per-epoch losses and validation
accuracy, best epoch, protocol, split; after training the best weights are scored once on the
test part, reported and never used for selection), ``results.png``. ``init: RUN_DIR|file.pt``
starts a run from another run's weights (resolved by :func:`toolkit.train.resolve_init`, the
Ultralytics runs' rule; the layers must match); ``config.yaml`` and the checkpoints record the
path and its ``init_sha256``, and the export bundle's ``model.json`` an ``init`` entry.

Entry points: :func:`train_run`, :func:`export_bundle`, :func:`load_bundle`,
:func:`evaluate_predictor`. ``torch`` is imported inside functions; the ONNX predictor never
imports it.
"""

from toolkit.models.grasp_network.bundle import (
    OnnxGraspNetPredictor,
    TorchGraspNetPredictor,
    evaluate_predictor,
    export_bundle,
    is_grasp_network_bundle,
    is_grasp_network_checkpoint,
    load_bundle,
    read_checkpoint,
)
from toolkit.models.grasp_network.config import (
    TASK,
    AugmentConfig,
    GraspNetworkConfig,
    default_run_dir,
    resolve_config,
)
from toolkit.models.grasp_network.data import GraspMapDataset, SceneData, load_scenes
from toolkit.models.grasp_network.decoding import DecodeConfig, decode_maps
from toolkit.models.grasp_network.network import INPUT_CHANNELS, MAP_NAMES, NetConfig, build_model
from toolkit.models.grasp_network.targets import make_targets
from toolkit.models.grasp_network.training import train_run
from toolkit.models.grasp_network.window import InputWindow, crop_window, full_window, prepare_input

__all__ = [
    "TASK",
    "AugmentConfig",
    "GraspNetworkConfig",
    "NetConfig",
    "DecodeConfig",
    "INPUT_CHANNELS",
    "MAP_NAMES",
    "InputWindow",
    "SceneData",
    "GraspMapDataset",
    "OnnxGraspNetPredictor",
    "TorchGraspNetPredictor",
    "build_model",
    "crop_window",
    "full_window",
    "prepare_input",
    "make_targets",
    "decode_maps",
    "load_scenes",
    "train_run",
    "export_bundle",
    "load_bundle",
    "read_checkpoint",
    "evaluate_predictor",
    "is_grasp_network_bundle",
    "is_grasp_network_checkpoint",
    "default_run_dir",
    "resolve_config",
]
