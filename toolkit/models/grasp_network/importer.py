"""``grasptk import grconvnet FILE --out RUN_DIR``: the published GR-ConvNet weights as a toolkit run.

The file is read by :func:`toolkit.models.grasp_network.legacy.read_legacy_module` (no code from
it runs), checked layer by layer against the ``grconvnet3`` architecture (kernel sizes, strides,
paddings, output paddings, channel counts; a mismatch names the layer), loaded strictly into
:func:`~toolkit.models.grasp_network.network.build_model`, and written as a run directory that
``export``, ``predict``, ``plan`` (``source=model:RUN_DIR``) and :func:`toolkit.models.load`
accept::

    RUN_DIR/weights/best.pt   toolkit grasp-network checkpoint (weights_only-loadable dict)
    RUN_DIR/config.yaml       the run config: arch grconvnet3, preprocess and decoding reference,
                              max_width_px 112 (training), width_scale_px 150 (reference decoding)
    RUN_DIR/model.json        source file, sha256, licence, training facts, preprocessing/decoding
    RUN_DIR/LICENSE           the licence text found beside the source file (when present)

Training facts are those of the published Cornell RGB-D checkpoints (skumra/robotic-grasping,
``cornell-randsplit-rgbd-grconvnet3-drop1-ch16``); :data:`PUBLISHED_SHA256` says which file a
hash is. A file with another hash is imported (its layers decide) but recorded as
``"published": false`` and its facts as unverified.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
from pathlib import Path

import numpy as np

from toolkit.errors import InputFileError, UserError
from toolkit.models.grasp_network.config import TASK, AugmentConfig, GraspNetworkConfig

__all__ = ["PUBLISHED_SHA256", "TRAINING_FACTS", "import_grconvnet", "grconvnet3_config", "sha256_file"]

#: The published Cornell RGB-D 16-channel checkpoints (file name -> sha256).
PUBLISHED_SHA256 = {
    "epoch_17_iou_0.96": "b63f22c4b18a6ff868c10ca4220839932a80fc5b5888d12dcf873a7758ad5f29",
    "epoch_20_iou_0.97": "7d7aec4e97dbcf566c096482ed0dce7856ab4a39b71b03cc75c8f13877339bf9",
    "epoch_30_iou_0.97": "ea6a5d2acc274a2ffe4feba0a03ac6401edd7eb6209c41cdd95826aef1b38c93",
}

#: How the published checkpoints were trained (per the authors' repository).
TRAINING_FACTS = {
    "repository": "skumra/robotic-grasping (Kumra, Joshi, Sahin, IROS 2020)",
    "folder": "trained-models/cornell-randsplit-rgbd-grconvnet3-drop1-ch16",
    "dataset": "Cornell Grasping Dataset, 885 images",
    "split": "image-wise: a shuffled 90 % (seed 123) of the 885 sorted Cornell images; the other 10 % "
             "validated",
    "split_note": "of the sample pcd0100-0129 only pcd0102 and pcd0117 are in the 10 %: every other "
                  "sample scene was training data",
    "input": "RGB-D (depth, R, G, B), 224 px crops centred on the ground truth, random rotation and zoom",
    "width_targets": "clip(length, 0, 112) / 112",
    "train_width_scale_px": 112.0,
    "reference_decode_width_scale_px": 150.0,
    "name_metric": "the iou in the file name is the authors' validation score on augmented crops with "
                   "older peak settings, not a Cornell test accuracy",
}

LICENCE = "BSD-3-Clause (skumra/robotic-grasping)"

#: Expected layer attributes of grconvnet3 (``c`` = base channels, ``i`` = input channels).
_LAYERS = {
    "conv1": ("Conv2d", "i", "c", 9, 1, 4, 0), "conv2": ("Conv2d", "c", "2c", 4, 2, 1, 0),
    "conv3": ("Conv2d", "2c", "4c", 4, 2, 1, 0), "conv4": ("ConvTranspose2d", "4c", "2c", 4, 2, 1, 1),
    "conv5": ("ConvTranspose2d", "2c", "c", 4, 2, 2, 1), "conv6": ("ConvTranspose2d", "c", "c", 9, 1, 4, 0),
    "pos_output": ("Conv2d", "c", 1, 2, 1, 0, 0), "cos_output": ("Conv2d", "c", 1, 2, 1, 0, 0),
    "sin_output": ("Conv2d", "c", 1, 2, 1, 0, 0), "width_output": ("Conv2d", "c", 1, 2, 1, 0, 0),
}
_RES_LAYERS = {"conv1": ("Conv2d", "4c", "4c", 3, 1, 1, 0), "conv2": ("Conv2d", "4c", "4c", 3, 1, 1, 0)}
_INPUTS = {4: "rgbd", 1: "depth", 3: "rgb"}


def sha256_file(path: str | os.PathLike) -> str:
    """Hex sha256 of a file."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _check_layer(path: Path, name: str, info: dict | None, spec: tuple, sizes: dict) -> None:
    if info is None:
        raise InputFileError(path, f"not a grconvnet3 model: layer {name} missing")
    cls, cin, cout, k, s, p, op = spec
    want = {"class": cls, "in_channels": sizes.get(cin, cin), "out_channels": sizes.get(cout, cout),
            "kernel_size": [k, k], "stride": [s, s], "padding": [p, p], "output_padding": [op, op],
            "dilation": [1, 1], "groups": 1}
    for key, value in want.items():
        got = str(info.get("class", "")).rsplit(".", 1)[-1] if key == "class" else info.get(key)
        if got != value:
            raise InputFileError(path, f"not a grconvnet3 model: {name}.{key} is {got!r}, expected {value!r}")


def grconvnet3_config(path: Path, modules: dict[str, dict], name: str,
                      width_scale_px: float | None = None) -> GraspNetworkConfig:
    """The run config of a read grconvnet3 module tree (layers checked; see the module docstring).

    Raises:
        InputFileError: a layer that is not grconvnet3's.
    """
    conv1 = modules.get("conv1") or {}
    c, cin = conv1.get("out_channels"), conv1.get("in_channels")
    if not isinstance(c, int) or cin not in _INPUTS:
        raise InputFileError(path, "not a grconvnet3 model: conv1 must map 1, 3 or 4 channels to c")
    sizes = {"i": cin, "c": c, "2c": 2 * c, "4c": 4 * c}
    for layer, spec in _LAYERS.items():
        _check_layer(path, layer, modules.get(layer), spec, sizes)
    blocks = sorted(int(m.group(1)) for k in modules if (m := re.fullmatch(r"res(\d+)", k)))
    if not blocks or blocks != list(range(1, len(blocks) + 1)):
        raise InputFileError(path, "not a grconvnet3 model: residual blocks res1..resN missing")
    for b in blocks:
        for layer, spec in _RES_LAYERS.items():
            _check_layer(path, f"res{b}.{layer}", modules.get(f"res{b}.{layer}"), spec, sizes)
    top = modules.get(".", {})
    p = float((modules.get("dropout_pos") or {}).get("p", 0.0)) if top.get("dropout") else 0.0
    return GraspNetworkConfig(arch="grconvnet3", input=_INPUTS[cin], channels=c, residual_blocks=len(blocks),
                              dropout=p, imgsz=224, crop_size=224, protocol="crop", preprocess="reference",
                              decoding="reference", max_width_px=TRAINING_FACTS["train_width_scale_px"],
                              width_scale_px=(TRAINING_FACTS["reference_decode_width_scale_px"]
                                              if width_scale_px is None else float(width_scale_px)),
                              augment=AugmentConfig(degrees=0.0, translate=0.0, scale=0.0, fliplr=0.0),
                              epochs=1, name=name, project=".")


def import_grconvnet(file: str | os.PathLike, out: str | os.PathLike, width_scale_px: float | None = None) -> dict:
    """Import a published GR-ConvNet legacy pickle into the run directory ``out``.

    Args:
        file: the checkpoint (e.g. ``epoch_30_iou_0.97``).
        out: the run directory to write (created; existing run files are replaced).
        width_scale_px: the run's decoding width scale; None = the reference's 150 (112 = the
            scale the weights were trained with).

    Returns:
        The ``model.json`` content.

    Raises:
        InputFileError: missing, truncated, foreign, tampered or not a grconvnet3 file.
    """
    import yaml

    from toolkit import __version__
    from toolkit.config import to_dict
    from toolkit.io import atomic_write_json, atomic_write_text
    from toolkit.models.grasp_network.bundle import _bundle_preprocessing, _save_checkpoint
    from toolkit.models.grasp_network.legacy import read_legacy_module
    from toolkit.models.grasp_network.network import build_model

    src = Path(file)
    if not src.is_file():
        raise UserError(f"{src}: checkpoint not found")
    digest = sha256_file(src)
    legacy = read_legacy_module(src)
    if not legacy.class_path.endswith(".GenerativeResnet"):
        raise InputFileError(src, f"not a GR-ConvNet model (top class {legacy.class_path})")
    run_dir = Path(out)
    if width_scale_px is not None and not width_scale_px > 0:
        raise UserError(f"width_scale_px must be > 0, got {width_scale_px}")
    cfg = grconvnet3_config(src, legacy.modules, run_dir.name, width_scale_px)
    import torch  # only once the file is known to be a grconvnet3 pickle

    model = build_model(cfg.net)
    state = {k: torch.from_numpy(np.array(v)) for k, v in legacy.state.items()}
    try:
        model.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        raise InputFileError(src, f"weights do not fit grconvnet3: {str(exc).splitlines()[0]}") from None
    model.eval()
    published = next((n for n, h in PUBLISHED_SHA256.items() if h == digest), None)
    resolved = to_dict(cfg)
    n_params = int(sum(p.numel() for p in model.parameters()))
    source = {"file": src.name, "path": str(src.resolve()), "sha256": digest, "published": published is not None,
              "published_name": published, "format": "legacy torch pickle (whole module)",
              "class": legacy.class_path, "n_tensors": len(legacy.state), "n_parameters": n_params}
    _save_checkpoint(run_dir / "weights" / "best.pt", {
        "task": TASK, "config": resolved, "epoch": None, "history": [], "best": {"epoch": None},
        "model_state": model.state_dict(), "imported_from": source, "toolkit_version": __version__})
    atomic_write_text(run_dir / "config.yaml", yaml.safe_dump(resolved, sort_keys=False))
    licence_file = src.parent / "LICENSE"
    if licence_file.is_file():
        shutil.copyfile(licence_file, run_dir / "LICENSE")
    epoch = re.search(r"epoch_(\d+)", src.name)
    meta = {
        "format": "grasptk-imported-run/1",
        "task": TASK,
        "kind": "imported",
        "names": ["grasp"],
        "weights": "weights/best.pt",
        "source": source,
        "licence": LICENCE if published else "unknown (not a published checkpoint; see the source)",
        "licence_file": "LICENSE" if licence_file.is_file() else None,
        "training": dict(TRAINING_FACTS, epoch=int(epoch.group(1)) if epoch else None,
                         verified=published is not None),
        "arch": cfg.arch,
        **_bundle_preprocessing(cfg),
        "width_scale_note": ("decoding multiplies the width map by width_scale_px = 150 as the reference "
                             "does, although the targets were trained as length / 112; set "
                             "width_scale_px: 112 for grasps of the trained size"),
        "toolkit_version": __version__,
    }
    atomic_write_json(run_dir / "model.json", meta)
    return meta
