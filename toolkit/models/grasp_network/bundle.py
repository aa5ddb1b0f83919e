"""Checkpoints, export bundles and the predictors that serve them."""

from __future__ import annotations

import io
import json
import os
import warnings
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

import numpy as np

from toolkit.errors import UserError
from toolkit.geometry import Grasp2D, OrientedBox
from toolkit.models.grasp_network.config import (
    BUNDLE_FORMAT,
    TASK,
    GraspNetworkConfig,
    resolve_config,
)
from toolkit.models.grasp_network.data import (
    SceneData,
)
from toolkit.models.grasp_network.decoding import DecodeConfig, decode_maps
from toolkit.models.grasp_network.network import INPUT_CHANNELS, MAP_NAMES
from toolkit.models.grasp_network.window import (
    InputWindow,
    base_window,
    gt_center,
    prepare_input,
    reference_input,
    window_inside,
)

# --------------------------------------------------------------------------------------------
# predictors


class _GraspNetPredictorBase:
    """Preprocessing, decoding and mapping back shared by the ONNX and PyTorch predictors.

    Attributes:
        task: ``"grasp"``.
        names: ``["grasp"]``.
        imgsz: network input side.
        meta: the bundle's ``model.json`` content (``input``, ``protocol``, ``crop_size``, ...).
        preprocess: ``toolkit`` or ``reference`` (:mod:`toolkit.models.grasp_network.window`).
        decode: the model's :class:`DecodeConfig` (profile, ``width_scale_px``).
    """

    task = "grasp"

    def __init__(self, meta: dict) -> None:
        self.meta = meta
        self.names = ["grasp"]
        self.imgsz = int(meta["imgsz"])
        self.input_kind = str(meta["input"])
        self.protocol = str(meta["protocol"])
        self.crop_size = int(meta["crop_size"])
        self.preprocess = str(meta.get("preprocess", "toolkit"))
        self.decode = DecodeConfig.from_meta(meta["decode"])

    def _run(self, x: np.ndarray) -> np.ndarray:
        """``(B, C, S, S)`` float32 -> ``(B, 4, S, S)`` float32 raw maps."""
        raise NotImplementedError

    def window(self, image_hw: tuple[int, int], center_xy=None) -> InputWindow:
        """The input window for an image of ``image_hw`` (crop centred on ``center_xy``)."""
        return base_window(self.protocol, image_hw, self.crop_size, self.imgsz, center_xy)

    def predict_maps(self, image_rgb: np.ndarray | None, depth: np.ndarray | None = None,
                     center_xy=None) -> tuple[np.ndarray, InputWindow]:
        """Raw maps ``(4, S, S)`` of one image and the window they refer to."""
        if depth is not None and np.ndim(depth) != 2:
            raise UserError(f"depth must be an (H, W) array in metres, got shape {np.shape(depth)}")
        if image_rgb is not None and (np.ndim(image_rgb) != 3 or np.shape(image_rgb)[2] != 3):
            raise UserError(f"image_rgb must be an (H, W, 3) uint8 array, got shape {np.shape(image_rgb)}")
        src = image_rgb if image_rgb is not None else depth
        if src is None:
            raise UserError("predict needs an RGB image or a depth image")
        win = self.window(np.shape(src)[:2], center_xy)
        return self._run(self.prepare(image_rgb, depth, win)[None])[0], win

    def prepare(self, image_rgb: np.ndarray | None, depth: np.ndarray | None, window: InputWindow) -> np.ndarray:
        """The network input ``(C, S, S)`` float32 of one image in ``window`` (the model's
        preprocessing profile)."""
        if self.preprocess == "reference":
            return reference_input(image_rgb, depth, self.input_kind, window)
        return prepare_input(image_rgb, depth, self.input_kind, window)

    def predict_grasps(self, image_rgb: np.ndarray | None, depth: np.ndarray | None = None,
                       conf: float | None = 0.0, top_k: int = 5, center_xy=None,
                       decode: DecodeConfig | None = None) -> list[Grasp2D]:
        """Ranked grasps in original image pixels.

        Args:
            image_rgb: ``(H, W, 3)`` uint8 RGB (None for a depth-only model).
            depth: ``(H, W)`` float32 metres (NaN = hole), for ``depth``/``rgbd`` models.
            conf: minimum smoothed quality (exclusive); None keeps every peak.
            top_k: maximum number of grasps.
            center_xy: ``crop`` protocol: window centre in original pixels (default: image
                centre; the reference evaluation uses the mean ground-truth corner).
            decode: decoding settings instead of the model's (e.g. another ``width_scale_px``).

        Returns:
            Grasp2D list, best first, centres inside the image (never in letterbox padding);
            jaw size = half the opening width.
        """
        maps, win = self.predict_maps(image_rgb, depth, center_xy)
        src = image_rgb if image_rgb is not None else depth
        inside = window_inside(np.shape(src)[:2], win)  # no grasp centres in letterbox padding
        grasps = decode_maps(maps, decode or self.decode, conf, top_k, mask=inside)
        return [win.grasp_to_original(g) for g in grasps]

    def predict(self, image_rgb: np.ndarray, depth: np.ndarray | None = None, conf: float | None = 0.0,
                top_k: int = 5) -> list[OrientedBox]:
        """The grasps as OrientedBox (``w`` = opening, class ``grasp``), for the common interface."""
        return [OrientedBox(g.x, g.y, g.width, g.height, g.angle_rad, 0, g.score, "grasp")
                for g in self.predict_grasps(image_rgb, depth, conf, top_k)]


class OnnxGraspNetPredictor(_GraspNetPredictorBase):
    """An export bundle (``model.onnx`` + ``model.json``) served with onnxruntime (no torch)."""

    def __init__(self, bundle_dir: str | os.PathLike, threads: int | None = None) -> None:
        import onnxruntime as ort

        d = Path(bundle_dir)
        d = d.parent if d.suffix.lower() == ".onnx" else d
        meta = read_bundle_meta(d)
        super().__init__(meta)
        onnx_path = d / meta.get("onnx", "model.onnx")
        if not onnx_path.is_file():
            raise UserError(f"{onnx_path}: ONNX model not found")
        opts = ort.SessionOptions()
        if threads:
            opts.intra_op_num_threads = int(threads)
        self.session = ort.InferenceSession(str(onnx_path), opts, providers=["CPUExecutionProvider"])
        self.input_name = self.session.get_inputs()[0].name

    def _run(self, x: np.ndarray) -> np.ndarray:
        return self.session.run(None, {self.input_name: np.ascontiguousarray(x, dtype=np.float32)})[0]


class TorchGraspNetPredictor(_GraspNetPredictorBase):
    """A ``.pt`` checkpoint of a grasp-network run (or a live model) served with PyTorch."""

    def __init__(self, weights: str | os.PathLike | None = None, device: str | None = None,
                 model=None, cfg: GraspNetworkConfig | None = None, checkpoint: dict | None = None) -> None:
        import torch

        if model is None:  # ``checkpoint``: an already read :func:`read_checkpoint` dict
            ckpt = checkpoint if checkpoint is not None else read_checkpoint(weights)
            cfg = resolve_config(ckpt["config"])
            model = _model_from_state(cfg, ckpt["model_state"])
        self.cfg = cfg
        super().__init__(_bundle_preprocessing(cfg))
        self.device = torch.device(device or "cpu")
        self.model = model.to(self.device).eval()

    def _run(self, x: np.ndarray) -> np.ndarray:
        import torch

        self.model.eval()
        with torch.no_grad():
            return self.model(torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32)).to(self.device)).cpu().numpy()


def read_bundle_meta(bundle_dir: str | os.PathLike) -> dict:
    """``model.json`` of a grasp-network bundle.

    Raises:
        InputFileError / UserError: missing, unreadable or of another task.
    """
    from toolkit.errors import InputFileError

    path = Path(bundle_dir) / "model.json"
    if not path.is_file():
        raise UserError(f"{path}: model.json not found (not an export bundle)")
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise InputFileError(path, f"not valid JSON: {exc}") from None
    if not isinstance(meta, dict) or meta.get("task") != TASK:
        raise InputFileError(path, f"not a {TASK} bundle (task {meta.get('task')!r})")
    return meta


def run_weights(path: str | os.PathLike) -> Path | None:
    """``path/weights/best.pt`` when ``path`` is a run folder (trained or imported) without an
    ONNX model of its own, else None."""
    p = Path(path)
    best = p / "weights" / "best.pt"
    return best if p.is_dir() and not (p / "model.onnx").is_file() and best.is_file() else None


def is_grasp_network_bundle(path: str | os.PathLike) -> bool:
    """True when ``path`` (a folder or its ``model.onnx``) has a ``model.json`` of this task, or
    is a grasp-network run folder (``weights/best.pt``)."""
    p = Path(path)
    d = p.parent if p.suffix.lower() == ".onnx" else p
    try:
        if json.loads((d / "model.json").read_text(encoding="utf-8")).get("task") == TASK:
            return True
    except (OSError, ValueError, AttributeError):
        pass
    best = run_weights(d)
    return best is not None and is_grasp_network_checkpoint(best)


def is_grasp_network_checkpoint(path: str | os.PathLike) -> bool:
    """True when ``path`` is a ``.pt`` written by :func:`train_run` or the importer (loads it on
    the CPU)."""
    p = Path(path)
    if p.suffix.lower() != ".pt" or not p.is_file():
        return False
    try:
        read_checkpoint(p)
    except UserError:
        return False
    return True


def load_bundle(path: str | os.PathLike, device: str | None = None) -> _GraspNetPredictorBase:
    """A predictor for a bundle folder, its ``model.onnx``, a run folder (trained or imported:
    its ``weights/best.pt``) or a run's ``.pt`` checkpoint.

    Raises:
        UserError: missing path or unknown kind.
    """
    p = Path(path)
    if not p.exists():
        raise UserError(f"{p}: model not found")
    if p.suffix.lower() == ".pt":
        return TorchGraspNetPredictor(p, device=device)
    if p.is_dir() and run_weights(p) is not None:
        return TorchGraspNetPredictor(run_weights(p), device=device)
    if p.is_dir() or p.suffix.lower() == ".onnx":
        return OnnxGraspNetPredictor(p)
    raise UserError(f"{p}: not a grasp-network model (expected a .pt, a .onnx, a run or a bundle folder)")


def evaluate_predictor(predictor: _GraspNetPredictorBase, scenes: Sequence[SceneData], iou_mode: str = "exact",
                       top_k: int = 1):
    """Cornell metric (``toolkit.metrics.evaluate``) of a predictor on loaded scenes, in the
    predictor's protocol (crop windows centred on each scene's ground truth).

    Returns:
        ``(MetricsResult, predictions {image_id: [Grasp2D]})``.
    """
    from toolkit.metrics import MetricConfig, evaluate

    preds, gts = {}, {}
    h, w = (scenes[0].hw if scenes else (480, 640))
    for s in scenes:
        center = gt_center(s.corners) if predictor.protocol == "crop" else None
        preds[s.image_id] = predictor.predict_grasps(s.rgb, s.depth, conf=None, top_k=max(5, top_k),
                                                     center_xy=center)
        gts[s.image_id] = s.corners
    mc = MetricConfig(protocol=predictor.protocol, crop_size_px=predictor.crop_size, iou_mode=iou_mode,
                      top_k=top_k, image_width_px=w, image_height_px=h)
    sizes = {s.image_id: (int(s.hw[1]), int(s.hw[0])) for s in scenes}
    return evaluate(preds, gts, mc, image_sizes_wh=sizes), preds


# --------------------------------------------------------------------------------------------
# checkpoints


def _bundle_preprocessing(cfg: GraspNetworkConfig) -> dict:
    """The preprocessing/decoding part of ``model.json`` (also what predictors read)."""
    return {
        "imgsz": cfg.imgsz,
        "input": cfg.input,
        "channels": list(INPUT_CHANNELS[cfg.input]),
        "protocol": cfg.protocol,
        "crop_size": cfg.crop_size,
        "preprocess": cfg.preprocess,
        "decode": asdict(cfg.decode),
    }


def _preprocessing_text(cfg: GraspNetworkConfig) -> dict:
    """Human-readable preprocessing of a bundle's ``model.json`` (the profile's rules)."""
    if cfg.preprocess == "reference":
        return {
            "window": ("reference crop: imgsz px, centre = mean of the ground-truth corners rounded half to "
                       "even, truncated; left = clamp(col - imgsz/2, 0, W - imgsz), same for top; no resize"),
            "rgb": "RGB order, uint8 / 255, minus one mean over all pixels and channels of the crop",
            "depth": "metres, crop minus its mean, clipped to [-1, 1] (holes inpainted first: cv2 NS, radius 1)",
            "layout": "NCHW float32, channels as 'channels'",
            "resampling": "none (an integer crop)",
        }
    return {
        "window": ("crop: crop_size px centred on a point (reference: mean ground-truth corner), clamped "
                   "inside the image, resized to imgsz" if cfg.protocol == "crop" else
                   "full: whole image scaled by imgsz / max(H, W), centred, zero padding"),
        "rgb": "RGB order, /255, minus the mean over the window's valid pixels, 0 outside the image",
        "depth": "metres, minus the mean over valid pixels, clipped to [-1, 1], 0 at holes/outside",
        "layout": "NCHW float32, channels as 'channels'",
        "resampling": "bilinear (cv2.warpAffine), pixel centres at +0.5",
    }


def _model_from_state(cfg: GraspNetworkConfig, state: dict):
    from toolkit.models.grasp_network.network import build_model

    model = build_model(cfg.net)
    model.load_state_dict(state)
    return model


def read_checkpoint(path) -> dict:
    """A grasp-network ``.pt`` (a dict with ``model_state``, ``config``, ...).

    Raises:
        InputFileError: not a grasp-network checkpoint.
    """
    import torch

    from toolkit.errors import InputFileError, first_line

    p = Path(path)
    if not p.is_file():
        raise UserError(f"{p}: checkpoint not found")
    try:
        ckpt = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - torch raises many kinds for bad files
        raise InputFileError(p, f"cannot read checkpoint: {first_line(exc)}") from None
    if not isinstance(ckpt, dict) or ckpt.get("task") != TASK or "model_state" not in ckpt:
        raise InputFileError(p, f"not a {TASK} checkpoint")
    return ckpt


def _save_checkpoint(path: Path, payload: dict) -> None:
    import torch

    from toolkit.io import atomic_write_bytes

    buf = io.BytesIO()
    torch.save(payload, buf)
    atomic_write_bytes(path, buf.getvalue())


# --------------------------------------------------------------------------------------------
# export


def export_bundle(run_dir: str | os.PathLike, weights: str = "best.pt", opset: int = 17) -> Path:
    """Export a run's weights to ``run_dir/export/`` (``model.onnx`` + ``model.json``).

    Uses the legacy TorchScript-based ONNX exporter (``dynamo=False``; the dynamo exporter needs
    onnxscript). Input ``input`` ``(B, C, S, S)`` float32, output ``maps`` ``(B, 4, S, S)``.

    Returns:
        The export folder.

    Raises:
        UserError: no such weights.
    """
    import torch

    from toolkit import __version__
    from toolkit.io import atomic_write_bytes, atomic_write_json

    run_dir = Path(run_dir)
    wpath = Path(weights) if Path(weights).is_absolute() else run_dir / "weights" / weights
    if not wpath.is_file() and weights == "best.pt":
        wpath = run_dir / "weights" / "last.pt"
    ckpt = read_checkpoint(wpath)
    cfg = resolve_config(ckpt["config"])
    model = _model_from_state(cfg, ckpt["model_state"]).eval()
    dummy = torch.zeros(1, cfg.net.in_channels, cfg.imgsz, cfg.imgsz)
    buf = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # the legacy exporter announces its removal
        torch.onnx.export(model, (dummy,), buf, dynamo=False, opset_version=opset, input_names=["input"],
                          output_names=["maps"], dynamic_axes={"input": {0: "batch"}, "maps": {0: "batch"}})
    out = run_dir / "export"
    atomic_write_bytes(out / "model.onnx", buf.getvalue())
    metrics_path = run_dir / "metrics.json"
    metrics = json.loads(metrics_path.read_text(encoding="utf-8")) if metrics_path.is_file() else {}
    run_meta_path = run_dir / "model.json"  # an imported run's record (source, licence, training)
    run_meta = json.loads(run_meta_path.read_text(encoding="utf-8")) if run_meta_path.is_file() else {}
    meta = {
        "format": BUNDLE_FORMAT,
        "task": TASK,
        "names": ["grasp"],
        "onnx": "model.onnx",
        "opset": opset,
        **_bundle_preprocessing(cfg),
        "preprocessing": _preprocessing_text(cfg),
        "input_name": "input",
        "output_name": "maps",
        "output_layout": {"shape": "(B, 4, imgsz, imgsz)", "channels": list(MAP_NAMES),
                          "width": "opening in input px / training scale (max_width_px); "
                                   "decoding multiplies by decode.width_scale_px"},
        "angle_convention": ("closing direction, atan2(dy, dx) in pixel coordinates (y down), wrapped to "
                             "[-pi/2, pi/2); angle = 0.5 * atan2(sin2t, cos2t)"),
        "jaw_size_rule": "height (jaw size) = half the opening width (the reference implementation's rule)",
        "weights": wpath.name,
        "epoch": ckpt.get("epoch"),
        "train_config": ckpt["config"],
        **({"init": {"weights": ckpt["config"].get("init"), "sha256": ckpt["init_sha256"]}}
           if ckpt.get("init_sha256") else {}),
        "metrics": {k: metrics.get(k) for k in ("best_epoch", "best_val_accuracy", "protocol", "split", "test")
                    if k in metrics},
        **{k: run_meta[k] for k in ("source", "licence", "training", "width_scale_note") if k in run_meta},
        "toolkit_version": __version__,
    }
    atomic_write_json(out / "model.json", meta)
    return out


