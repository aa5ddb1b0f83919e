"""Trained detectors behind one predictor interface: ``.pt`` (Ultralytics) or an export bundle.

    from toolkit.models import load
    model = load("training/grasps-obb/weights/best.pt")     # or ".../export/" or ".../model.onnx"
    model.task                    # "obb" | "detect" | "grasp"
    model.names                   # class names by id
    model.predict(image_rgb, conf=0.25)         # list[OrientedBox], original pixels, best first
    model.predict_grasps(image_rgb, conf=0.25)  # list[Grasp2D] (grasp models)

A bundle folder (``model.onnx`` + ``model.json``) loads with onnxruntime and numpy only; this
package imports neither torch nor ultralytics unless a ``.pt`` is loaded.

The grasp task is an OBB model whose classes are :data:`toolkit.labels.grasps.GRASP_CLASS_NAMES`;
its boxes become grasps with :func:`toolkit.labels.grasps.obb_to_grasp` (the class says whether
the closing direction runs along the box's long or short side).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Protocol

import numpy as np

from toolkit.errors import InputFileError, UserError, first_line
from toolkit.geometry import Grasp2D, OrientedBox

__all__ = ["Predictor", "load", "infer_task", "boxes_to_grasps", "checked_conf", "DEFAULT_CONF", "TASKS"]

TASKS = ("obb", "detect", "grasp")

#: The grasp classes, used when toolkit.labels.grasps is not importable (must match it).
_GRASP_NAMES_FALLBACK = ("grasp", "grasp_short")


class Predictor(Protocol):
    """What :func:`load` returns."""

    task: str
    names: list[str]
    imgsz: int

    def predict(self, image_rgb: np.ndarray, conf: float = 0.25) -> list[OrientedBox]: ...

    def predict_grasps(self, image_rgb: np.ndarray, conf: float = 0.25, depth: np.ndarray | None = None,
                       center_xy=None) -> list[Grasp2D]:
        """Ranked grasps. ``depth`` (H, W) metres feeds depth/RGB-D grasp networks; ``center_xy``
        centres a crop-protocol network's window; models that need neither ignore them."""


#: the confidence threshold of a model with no validated one (Ultralytics' prediction default;
#: export bundles record it as ``nms.conf_default``)
DEFAULT_CONF = 0.25


def checked_conf(value) -> float | None:
    """A recorded confidence threshold as a float in ``(0, 1]``, or None (absent or not a valid one)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        return None
    return v if 0.0 < v <= 1.0 else None


def grasp_class_names() -> tuple[str, ...]:
    """The grasp model's class names (from :mod:`toolkit.labels.grasps`)."""
    try:
        from toolkit.labels.grasps import GRASP_CLASS_NAMES
    except ImportError:
        return _GRASP_NAMES_FALLBACK
    return tuple(GRASP_CLASS_NAMES)


def infer_task(ultralytics_task: str, names: list[str]) -> str:
    """``"grasp"`` for an OBB model with exactly the grasp classes, else the Ultralytics task."""
    if ultralytics_task == "obb" and tuple(names) == grasp_class_names():
        return "grasp"
    if ultralytics_task not in ("obb", "detect"):
        raise UserError(f"unsupported model task {ultralytics_task!r}; supported: obb, detect")
    return ultralytics_task


def boxes_to_grasps(task: str, boxes: list[OrientedBox]) -> list[Grasp2D]:
    """Grasp-model boxes -> Grasp2D (order and scores kept) via ``obb_to_grasp``.

    Raises:
        UserError: the model is not a grasp model.
    """
    if task != "grasp":
        raise UserError(f"predict_grasps needs a grasp model (classes {', '.join(grasp_class_names())}); "
                        f"this model's task is {task!r}")
    from toolkit.labels.grasps import obb_to_grasp

    return [obb_to_grasp(b) for b in boxes]


def load(path: str | os.PathLike, imgsz: int | None = None, device: str | None = None,
         threads: int | None = None) -> Predictor:
    """Load a ``.pt`` checkpoint or an export bundle (folder or its ``model.onnx``).

    Args:
        path: ``*.pt``, a bundle folder, ``*.onnx`` with ``model.json`` beside it, or a
            grasp-network run folder (trained, or imported by ``grasptk import grconvnet``).
        imgsz: ``.pt`` only: network input side (default: the training ``imgsz``).
        device: ``.pt`` only: torch device (default ``cpu``).
        threads: bundle only: onnxruntime intra-op threads (default: onnxruntime's choice).

    Raises:
        UserError: path missing or of an unknown kind.
    """
    p = Path(path)
    if not p.exists():
        raise UserError(f"{p}: model not found")
    from toolkit.models.grasp_network import is_grasp_network_bundle, load_bundle

    if p.is_dir() or p.suffix.lower() == ".onnx":
        if is_grasp_network_bundle(p):
            return load_bundle(p)
        from toolkit.models.onnx_predictor import OnnxPredictor

        return OnnxPredictor(p, threads=threads)
    if p.suffix.lower() == ".pt":
        from toolkit.models.grasp_network import TorchGraspNetPredictor, read_checkpoint

        try:  # read once: a grasp-network checkpoint is served from this very read
            ckpt = read_checkpoint(p)
        except UserError:  # not one (an Ultralytics checkpoint fails at its first class)
            ckpt = None
        if ckpt is not None:
            return TorchGraspNetPredictor(p, device=device, checkpoint=ckpt)
        from toolkit.models.ultralytics_adapter import UltralyticsPredictor

        try:
            return UltralyticsPredictor(p, imgsz=imgsz, device=device)
        except UserError:
            raise
        except Exception as exc:  # noqa: BLE001 - a corrupt file fails anywhere inside Ultralytics / torch
            raise InputFileError(p, f"not a readable grasp-network or Ultralytics checkpoint: {first_line(exc)}") from None
    raise UserError(f"{p}: not a model (expected a .pt, a .onnx or an export bundle folder)")
