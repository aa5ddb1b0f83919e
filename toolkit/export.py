"""Export bundles: ``RUN_DIR/export/model.onnx`` + ``model.json``, loadable without Ultralytics.

``model.json`` records everything a robot-side consumer needs to reproduce the toolkit's
predictions with onnxruntime alone (:class:`toolkit.models.onnx_predictor.OnnxPredictor` is the
reference consumer): task and class names, input size and preprocessing, output layout, angle
convention and the grasp-axis rule, NMS settings, the training config, the validation metrics
(with ``conf_f1``, the confidence where the validation F1 peaked: the threshold the planners
predict with unless told otherwise; null when no threshold made the model useful), and the
toolkit / Ultralytics / ONNX versions.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import yaml

from toolkit import __version__
from toolkit.errors import UserError
from toolkit.io import atomic_write_bytes, atomic_write_json
from toolkit.models import DEFAULT_CONF

__all__ = ["export_run", "bundle_metadata", "FORMATS", "DEFAULT_NMS", "GRASP_AXIS_RULE"]

FORMATS = ("onnx",)
BUNDLE_FORMAT = "grasptk-onnx-bundle"
BUNDLE_VERSION = 1

#: NMS used by bundles: the same as Ultralytics 8.4.190's ``.pt`` prediction, so both agree.
DEFAULT_NMS = {"iou_threshold": 0.7, "iou_kind": "probiou", "method": "fast", "agnostic": False,
               "max_det": 300, "conf_default": DEFAULT_CONF}
_DETECT_NMS = {**DEFAULT_NMS, "iou_kind": "box", "method": "greedy"}

#: Fallback description; the authoritative rule is toolkit.labels.grasps (its GRASP_AXIS_RULE
#: or obb_to_grasp's docstring is copied into model.json when importable).
GRASP_AXIS_RULE = (
    "A grasp rectangle is stored as an OBB whose class says which side the gripper closes along: "
    "class 0 'grasp' = closing direction along the box's long side, class 1 'grasp_short' = along "
    "the short side. Grasp2D: angle_rad = closing direction, width = opening along it, height = "
    "jaw size (toolkit.labels.grasps.obb_to_grasp)."
)


def _grasp_axis_rule() -> str:
    try:
        import toolkit.labels.grasps as grasps
    except ImportError:
        return GRASP_AXIS_RULE
    rule = getattr(grasps, "GRASP_AXIS_RULE", None) or (grasps.obb_to_grasp.__doc__ or "").strip()
    return " ".join(rule.split()) or GRASP_AXIS_RULE


def _read_optional(path: Path, loader):
    if not path.is_file():
        return None
    try:
        return loader(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, yaml.YAMLError) as exc:
        raise UserError(f"{path}: not readable ({exc})") from None


def bundle_metadata(task: str, ultralytics_task: str, names: list[str], imgsz: int,
                    input_name: str, output_name: str, output_shape: list, training_config,
                    metrics, versions: dict) -> dict:
    """The ``model.json`` document (pure; see module docstring for the fields)."""
    nc = len(names)
    has_angle = ultralytics_task == "obb"
    channels = 4 + nc + (1 if has_angle else 0)
    if output_shape and len(output_shape) == 3 and isinstance(output_shape[1], int) and output_shape[1] != channels:
        raise UserError(f"exported output {output_shape} does not have {channels} channels "
                        f"(4 + {nc} classes{' + angle' if has_angle else ''}); Ultralytics version mismatch?")
    layout = "cx, cy, w, h (input pixels), " + ", ".join(f"score[{n}]" for n in names)
    layout += ", angle_rad" if has_angle else ""
    meta = {
        "format": BUNDLE_FORMAT,
        "format_version": BUNDLE_VERSION,
        "task": task,
        "ultralytics_task": ultralytics_task,
        "names": list(names),
        "input": {
            "name": input_name, "shape": [1, 3, imgsz, imgsz], "imgsz": imgsz, "dtype": "float32",
            "layout": "NCHW", "color": "RGB", "scale": "pixel / 255",
            "preprocessing": ("letterbox: r = min(S/H, S/W); resize (bilinear) to (round(W r), round(H r)); "
                              "pad with 114 split evenly (top = round(dh/2 - 0.1), left = round(dw/2 - 0.1))"),
            "pad_value": 114,
        },
        "output": {
            "name": output_name, "shape": output_shape, "has_angle": has_angle, "channels": channels,
            "layout": f"(batch, {channels}, anchors): {layout}; scores are sigmoid probabilities; no NMS in the graph",
            "postprocessing": ("best class score > conf; per-class NMS (see nms); boxes back to original pixels: "
                               "(x - pad_x) / gain_x, (y - pad_y) / gain_y, w / gain_x, h / gain_y"
                               + ("" if has_angle else "; clip to the image")),
        },
        "angle_convention": (
            "OrientedBox: centre (cx, cy) px, w along angle_rad, h across it; pixel frame x right, y down, "
            "angles atan2(dy, dx) (positive = clockwise on screen); the raw head angle lies in [-pi/4, 3pi/4) "
            "and toolkit types wrap it to [-pi/2, pi/2) (a box and its half-turn are the same box)"
        ) if has_angle else "axis-aligned boxes: angle_rad = 0",
        "nms": dict(DEFAULT_NMS if has_angle else _DETECT_NMS),
        "training_config": training_config,
        "metrics": metrics,
        "versions": versions,
    }
    if task == "grasp":
        meta["grasp_axis_rule"] = _grasp_axis_rule()
    return meta


def _weights(run_dir: Path) -> Path:
    for name in ("best.pt", "last.pt"):
        p = run_dir / "weights" / name
        if p.is_file():
            return p
    raise UserError(f"{run_dir}: no weights/best.pt or weights/last.pt (is this a training run folder?)")


def export_run(run_dir: str | os.PathLike, fmt: str = "onnx", imgsz: int | None = None,
               opset: int | None = None) -> Path:
    """Export a run's best weights to ``run_dir/export/`` (``model.onnx`` + ``model.json``).

    Args:
        run_dir: a ``training/<run>`` folder (``weights/best.pt``; ``config.yaml`` and
            ``metrics.json`` are copied into the metadata when present).
        fmt: ``"onnx"``.
        imgsz: square input side (default: the training ``imgsz``).
        opset: ONNX opset (default: Ultralytics' choice).

    Returns:
        The bundle folder.
    """
    if fmt not in FORMATS:
        raise UserError(f"unknown export format {fmt!r}; valid: {', '.join(FORMATS)}")
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise UserError(f"{run_dir}: run folder not found")
    weights = _weights(run_dir)
    config = _read_optional(run_dir / "config.yaml", yaml.safe_load)
    metrics = _read_optional(run_dir / "metrics.json", json.loads)

    from toolkit.models.ultralytics_adapter import import_ultralytics

    ultralytics = import_ultralytics()
    from ultralytics import YOLO

    from toolkit.models import infer_task

    model = YOLO(str(weights))
    names = [model.names[i] for i in sorted(model.names)]
    imgsz = int(imgsz or (config or {}).get("imgsz") or model.overrides.get("imgsz") or 640)
    kwargs = {"format": "onnx", "imgsz": imgsz, "dynamic": False, "simplify": True, "nms": False,
              "device": "cpu", "verbose": False}
    if opset:
        kwargs["opset"] = int(opset)
    produced = Path(model.export(**kwargs))
    out_dir = run_dir / "export"
    onnx_path = atomic_write_bytes(out_dir / "model.onnx", produced.read_bytes())
    if produced.resolve() != onnx_path.resolve():
        produced.unlink(missing_ok=True)

    import onnx
    import onnxruntime as ort
    import torch

    session = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    inp, out = session.get_inputs()[0], session.get_outputs()[0]
    opset_used = max((o.version for o in onnx.load(str(onnx_path)).opset_import if o.domain in ("", "ai.onnx")),
                     default=None)
    versions = {"toolkit": __version__, "ultralytics": ultralytics.__version__, "torch": torch.__version__,
                "onnx": onnx.__version__, "onnxruntime": ort.__version__, "opset": opset_used}
    meta = bundle_metadata(infer_task(model.task, names), model.task, names, imgsz, inp.name, out.name,
                           list(out.shape), config, metrics, versions)
    meta["source_weights"] = str(weights)
    atomic_write_json(out_dir / "model.json", meta)
    return out_dir
