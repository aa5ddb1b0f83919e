"""The export bundle's predictor: onnxruntime + numpy only (never imports torch or ultralytics).

Pipeline, the same as Ultralytics 8.4.190's ``.pt`` prediction with ``rect=False``:

1. **Letterbox** the RGB image into the square ``imgsz`` input: scale ``r = min(S/H, S/W)``,
   resize with bilinear interpolation to ``(round(W r), round(H r))``, pad with grey 114
   split evenly (``top = round(dh/2 - 0.1)``), then ``float32 / 255``, NCHW.
2. **Decode** the raw output ``(1, 4 + nc [+ 1], anchors)``: ``cx, cy, w, h`` in input pixels,
   per-class sigmoid scores, and for OBB heads the angle in radians (``w`` along it).
3. **Filter** by the best class score (> ``conf``), **NMS** per class (:mod:`toolkit.models.nms`,
   settings from ``model.json``), keep ``max_det``.
4. **Map back** to original pixels: subtract the padding, divide by the per-axis gain; detect
   boxes are clipped to the image, OBBs are not (as Ultralytics).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import cv2
import numpy as np

from toolkit.errors import UserError
from toolkit.geometry import OrientedBox
from toolkit.models.nms import nms

__all__ = ["letterbox", "LetterboxParams", "decode_output", "OnnxPredictor", "read_bundle_meta"]

PAD_VALUE = 114


class LetterboxParams(tuple):
    """``(gain_x, gain_y, pad_x_px, pad_y_px)`` of one letterboxed image."""

    __slots__ = ()

    def __new__(cls, gain_x: float, gain_y: float, pad_x: int, pad_y: int):
        return super().__new__(cls, (gain_x, gain_y, pad_x, pad_y))


def letterbox(image_rgb: np.ndarray, size_px: int) -> tuple[np.ndarray, LetterboxParams]:
    """Resize keeping aspect ratio and pad to a ``size_px`` square (Ultralytics' LetterBox).

    Args:
        image_rgb: ``(H, W, 3)`` uint8.
        size_px: output side.

    Returns:
        ``(padded (size_px, size_px, 3) uint8, LetterboxParams)``.
    """
    h, w = image_rgb.shape[:2]
    r = min(size_px / h, size_px / w)
    new_w, new_h = max(round(w * r), 1), max(round(h * r), 1)
    img = image_rgb if (w, h) == (new_w, new_h) else cv2.resize(image_rgb, (new_w, new_h), interpolation=cv2.INTER_LINEAR)
    dw, dh = (size_px - new_w) / 2, (size_px - new_h) / 2
    top, bottom = round(dh - 0.1), round(dh + 0.1)
    left, right = round(dw - 0.1), round(dw + 0.1)
    img = cv2.copyMakeBorder(img, top, bottom, left, right, cv2.BORDER_CONSTANT, value=(PAD_VALUE,) * 3)
    pad_x, pad_y = round((size_px - new_w) / 2 - 0.1), round((size_px - new_h) / 2 - 0.1)
    return img, LetterboxParams(new_w / w, new_h / h, pad_x, pad_y)


def to_input_tensor(padded_rgb: np.ndarray) -> np.ndarray:
    """``(S, S, 3)`` uint8 -> ``(1, 3, S, S)`` float32 in ``[0, 1]``."""
    return np.ascontiguousarray(padded_rgb.transpose(2, 0, 1)[None], dtype=np.float32) / np.float32(255.0)


def decode_output(raw: np.ndarray, nc: int, has_angle: bool, conf: float):
    """Candidates above ``conf`` from one image's raw head output.

    Args:
        raw: ``(4 + nc [+ 1], anchors)`` float.
        nc: number of classes.
        has_angle: OBB head (last channel = angle in radians).
        conf: score threshold (strict, as Ultralytics).

    Returns:
        ``(xywhr (K, 5) input px, scores (K,), class_ids (K,))``.
    """
    pred = np.asarray(raw, dtype=np.float64).T
    expected = 4 + nc + (1 if has_angle else 0)
    if pred.shape[1] != expected:
        raise ValueError(f"output has {pred.shape[1]} channels, expected {expected} (4 + nc={nc}"
                         f"{' + angle' if has_angle else ''})")
    cls_scores = pred[:, 4:4 + nc]
    scores = cls_scores.max(axis=1)
    keep = scores > conf
    pred, cls_scores, scores = pred[keep], cls_scores[keep], scores[keep]
    angle = pred[:, 4 + nc] if has_angle else np.zeros(len(pred))
    xywhr = np.column_stack([pred[:, :4], angle])
    return xywhr, scores, cls_scores.argmax(axis=1)


def unletterbox(xywhr: np.ndarray, params: LetterboxParams, image_hw: tuple[int, int],
                clip: bool) -> np.ndarray:
    """Map ``(K, 5)`` boxes from input pixels back to the original image.

    ``clip`` (detect boxes) clips the axis-aligned extent to the image, as Ultralytics does.
    """
    gx, gy, px, py = params
    out = np.array(xywhr, dtype=np.float64, copy=True).reshape(-1, 5)
    out[:, 0] = (out[:, 0] - px) / gx
    out[:, 1] = (out[:, 1] - py) / gy
    out[:, 2] /= gx
    out[:, 3] /= gy
    if clip and len(out):
        h, w = image_hw
        x0 = np.clip(out[:, 0] - out[:, 2] / 2, 0, w)
        x1 = np.clip(out[:, 0] + out[:, 2] / 2, 0, w)
        y0 = np.clip(out[:, 1] - out[:, 3] / 2, 0, h)
        y1 = np.clip(out[:, 1] + out[:, 3] / 2, 0, h)
        out[:, :4] = np.column_stack([(x0 + x1) / 2, (y0 + y1) / 2, x1 - x0, y1 - y0])
    return out


def read_bundle_meta(path: str | os.PathLike) -> tuple[Path, dict]:
    """Locate ``model.onnx`` and read ``model.json`` from a bundle folder or an ``.onnx`` path.

    Returns:
        ``(onnx_path, meta)``.

    Raises:
        UserError: missing files or an unreadable ``model.json``.
    """
    p = Path(path)
    onnx_path = p / "model.onnx" if p.is_dir() else p
    meta_path = onnx_path.with_suffix(".json")
    if not onnx_path.is_file():
        raise UserError(f"{onnx_path}: ONNX model not found")
    if not meta_path.is_file():
        raise UserError(f"{meta_path}: bundle metadata not found (an export bundle has model.onnx + model.json)")
    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise UserError(f"{meta_path}: not readable JSON ({exc})") from None
    for key in ("task", "names", "input", "output", "nms"):
        if key not in meta:
            raise UserError(f"{meta_path}: missing key {key!r}")
    return onnx_path, meta


class OnnxPredictor:
    """An export bundle behind the toolkit's predictor interface (see module docstring).

    Attributes:
        task: ``"obb"``, ``"detect"`` or ``"grasp"``.
        names: class names by id.
        imgsz: square network input side in pixels.
        meta: the bundle's ``model.json``.
        validated_conf: the confidence where the model's validation F1 peaked (``model.json``
            ``metrics.conf_f1``), or None (not recorded, or no useful threshold).
    """

    def __init__(self, path: str | os.PathLike, threads: int | None = None) -> None:
        import onnxruntime as ort

        self.onnx_path, self.meta = read_bundle_meta(path)
        opts = ort.SessionOptions()
        if threads:
            opts.intra_op_num_threads = int(threads)
        self.session = ort.InferenceSession(str(self.onnx_path), opts, providers=["CPUExecutionProvider"])
        self.input_name = self.session.get_inputs()[0].name
        self.task = self.meta["task"]
        self.names = list(self.meta["names"])
        self.imgsz = int(self.meta["input"]["imgsz"])
        self.has_angle = bool(self.meta["output"]["has_angle"])
        self.nms_settings = dict(self.meta["nms"])
        from toolkit.models import checked_conf

        self.validated_conf = checked_conf((self.meta.get("metrics") or {}).get("conf_f1"))

    def raw(self, image_rgb: np.ndarray) -> tuple[np.ndarray, LetterboxParams]:
        """Letterbox + run: ``((4 + nc [+ 1], anchors) float32, LetterboxParams)``."""
        padded, params = letterbox(np.asarray(image_rgb), self.imgsz)
        out = self.session.run(None, {self.input_name: to_input_tensor(padded)})[0]
        return out[0], params

    def predict(self, image_rgb: np.ndarray, conf: float = 0.25) -> list[OrientedBox]:
        """Detections in one image.

        Args:
            image_rgb: ``(H, W, 3)`` uint8, RGB.
            conf: confidence threshold.

        Returns:
            OrientedBoxes in original-image pixels, best first (detect boxes have angle 0).
        """
        image_rgb = np.asarray(image_rgb)
        if image_rgb.ndim != 3 or image_rgb.shape[2] != 3:
            raise ValueError(f"image must be (H, W, 3) RGB, got shape {image_rgb.shape}")
        raw, params = self.raw(image_rgb)
        xywhr, scores, cls = decode_output(raw, len(self.names), self.has_angle, conf)
        s = self.nms_settings
        keep = nms(xywhr, scores, cls, float(s["iou_threshold"]), s["iou_kind"], s["method"],
                   bool(s.get("agnostic", False)), int(s.get("max_det", 300)))
        boxes = unletterbox(xywhr[keep], params, image_rgb.shape[:2], clip=not self.has_angle)
        return [OrientedBox(*(float(v) for v in b[:4]), float(b[4]), int(c), float(sc), self.names[int(c)])
                for b, sc, c in zip(boxes, scores[keep], cls[keep])]

    def predict_grasps(self, image_rgb: np.ndarray, conf: float = 0.25, depth=None, center_xy=None):
        """Grasp2D list (grasp task only), best first; see :func:`toolkit.models.boxes_to_grasps`.
        ``depth`` and ``center_xy`` are accepted for interface parity with the grasp network and
        ignored (these models see the whole RGB image)."""
        from toolkit.models import boxes_to_grasps

        return boxes_to_grasps(self.task, self.predict(image_rgb, conf))
