"""Non-maximum suppression for rotated and axis-aligned boxes, numpy only (no torch).

Three overlap measures:

* ``"probiou"``: the probabilistic IoU of Gaussian boxes (Llerena et al. 2021) that Ultralytics
  8.4 uses for rotated NMS; with ``method="fast"`` the result matches Ultralytics' ``.pt``
  prediction (default for OBB bundles, so ``.pt`` and ONNX agree).
* ``"polygon"``: exact polygon IoU via :func:`toolkit.geometry.iou_exact_matrix` (the geometric
  overlap; an option for users who want NMS on the true rectangle overlap).
* ``"box"``: axis-aligned IoU of ``xyxy`` boxes (detection models, greedy like torchvision).

Two suppression rules:

* ``"fast"`` (Fast-NMS, Bolya et al. 2019; Ultralytics' rotated NMS): after sorting by score,
  a box is dropped when *any* higher-scored box overlaps it by more than the threshold, even one
  that was itself dropped.
* ``"greedy"``: classic NMS; only kept boxes suppress.

Classes are suppressed separately unless ``agnostic``.
"""

from __future__ import annotations

import numpy as np

from toolkit.geometry import iou_exact_matrix, rect_to_corners

__all__ = ["probiou_matrix", "polygon_iou_matrix", "box_iou_matrix", "suppress", "nms",
           "IOU_KINDS", "METHODS"]

IOU_KINDS = ("probiou", "polygon", "box")
METHODS = ("fast", "greedy")


def _covariance(xywhr: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Covariance ``[[a, c], [c, b]]`` of the uniform box distribution, each ``(N,)``."""
    w2, h2 = xywhr[:, 2] ** 2 / 12.0, xywhr[:, 3] ** 2 / 12.0
    cos, sin = np.cos(xywhr[:, 4]), np.sin(xywhr[:, 4])
    return w2 * cos**2 + h2 * sin**2, w2 * sin**2 + h2 * cos**2, (w2 - h2) * cos * sin


def probiou_matrix(a_xywhr, b_xywhr, eps: float = 1e-7) -> np.ndarray:
    """All-pairs probabilistic IoU (Ultralytics' ``batch_probiou`` formula).

    Args:
        a_xywhr: ``(N, 5)`` boxes ``cx, cy, w, h, angle_rad``.
        b_xywhr: ``(M, 5)``.
        eps: numerical floor, as Ultralytics.

    Returns:
        ``(N, M)`` float64 in ``[0, 1]``.
    """
    a = np.asarray(a_xywhr, dtype=np.float64).reshape(-1, 5)
    b = np.asarray(b_xywhr, dtype=np.float64).reshape(-1, 5)
    x1, y1 = a[:, 0:1], a[:, 1:2]
    x2, y2 = b[None, :, 0], b[None, :, 1]
    a1, b1, c1 = (v[:, None] for v in _covariance(a))
    a2, b2, c2 = (v[None] for v in _covariance(b))
    den = (a1 + a2) * (b1 + b2) - (c1 + c2) ** 2 + eps
    t1 = ((a1 + a2) * (y1 - y2) ** 2 + (b1 + b2) * (x1 - x2) ** 2) / den * 0.25
    t2 = ((c1 + c2) * (x2 - x1) * (y1 - y2)) / den * 0.5
    det1 = np.clip(a1 * b1 - c1**2, 0, None)
    det2 = np.clip(a2 * b2 - c2**2, 0, None)
    t3 = np.log(((a1 + a2) * (b1 + b2) - (c1 + c2) ** 2) / (4 * np.sqrt(det1 * det2) + eps) + eps) * 0.5
    bd = np.clip(t1 + t2 + t3, eps, 100.0)
    hd = np.sqrt(1.0 - np.exp(-bd) + eps)
    return 1.0 - hd


def polygon_iou_matrix(a_xywhr, b_xywhr) -> np.ndarray:
    """All-pairs exact polygon IoU of rotated boxes ``(N, 5)`` x ``(M, 5)`` -> ``(N, M)``."""
    a = np.asarray(a_xywhr, dtype=np.float64).reshape(-1, 5)
    b = np.asarray(b_xywhr, dtype=np.float64).reshape(-1, 5)
    ca = rect_to_corners(a[:, 0], a[:, 1], a[:, 4], a[:, 2], a[:, 3]).reshape(-1, 4, 2)
    cb = rect_to_corners(b[:, 0], b[:, 1], b[:, 4], b[:, 2], b[:, 3]).reshape(-1, 4, 2)
    return iou_exact_matrix(ca, cb)


def box_iou_matrix(a_xyxy, b_xyxy) -> np.ndarray:
    """All-pairs axis-aligned IoU ``(N, 4)`` x ``(M, 4)`` -> ``(N, M)``."""
    a = np.asarray(a_xyxy, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b_xyxy, dtype=np.float64).reshape(-1, 4)
    lt = np.maximum(a[:, None, :2], b[None, :, :2])
    rb = np.minimum(a[:, None, 2:], b[None, :, 2:])
    inter = np.prod(np.clip(rb - lt, 0, None), axis=2)
    area_a = np.prod(np.clip(a[:, 2:] - a[:, :2], 0, None), axis=1)
    area_b = np.prod(np.clip(b[:, 2:] - b[:, :2], 0, None), axis=1)
    union = area_a[:, None] + area_b[None] - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)


def _xywh_to_xyxy(xywh: np.ndarray) -> np.ndarray:
    return np.column_stack([xywh[:, 0] - xywh[:, 2] / 2, xywh[:, 1] - xywh[:, 3] / 2,
                            xywh[:, 0] + xywh[:, 2] / 2, xywh[:, 1] + xywh[:, 3] / 2])


def _overlap(kind: str, boxes: np.ndarray) -> np.ndarray:
    if kind == "probiou":
        return probiou_matrix(boxes, boxes)
    if kind == "polygon":
        return polygon_iou_matrix(boxes, boxes)
    if kind == "box":
        xyxy = _xywh_to_xyxy(boxes[:, :4])
        return box_iou_matrix(xyxy, xyxy)
    raise ValueError(f"unknown IoU kind {kind!r}; valid: {', '.join(IOU_KINDS)}")


def suppress(boxes_xywhr, scores, iou_threshold: float, kind: str = "probiou",
             method: str = "fast") -> np.ndarray:
    """NMS within one class.

    Args:
        boxes_xywhr: ``(N, 5)`` ``cx, cy, w, h, angle_rad`` (the angle is ignored for ``"box"``).
        scores: ``(N,)``.
        iou_threshold: a box overlapping a suppressor by more than this is dropped.
        kind: one of :data:`IOU_KINDS`.
        method: one of :data:`METHODS`.

    Returns:
        ``(K,)`` int64 indices of kept boxes, highest score first.
    """
    boxes = np.asarray(boxes_xywhr, dtype=np.float64).reshape(-1, 5)
    scores = np.asarray(scores, dtype=np.float64).reshape(-1)
    if len(boxes) == 0:
        return np.zeros(0, dtype=np.int64)
    order = np.argsort(-scores, kind="stable")
    iou = _overlap(kind, boxes[order])
    if method == "fast":
        upper = np.triu(iou, k=1)
        keep = ~np.any(upper > iou_threshold, axis=0)
        return order[keep].astype(np.int64)
    if method != "greedy":
        raise ValueError(f"unknown NMS method {method!r}; valid: {', '.join(METHODS)}")
    alive = np.ones(len(order), dtype=bool)
    kept = []
    for i in range(len(order)):
        if not alive[i]:
            continue
        kept.append(i)
        alive[i + 1:] &= ~(iou[i, i + 1:] > iou_threshold)
    return order[np.asarray(kept, dtype=np.int64)]


def nms(boxes_xywhr, scores, class_ids, iou_threshold: float = 0.7, kind: str = "probiou",
        method: str = "fast", agnostic: bool = False, max_det: int = 300) -> np.ndarray:
    """Class-aware NMS over a set of candidate boxes.

    Args:
        boxes_xywhr: ``(N, 5)``.
        scores: ``(N,)``.
        class_ids: ``(N,)`` ints.
        iou_threshold, kind, method: see :func:`suppress`.
        agnostic: suppress across classes.
        max_det: keep at most this many (highest scores).

    Returns:
        ``(K,)`` int64 indices, highest score first.
    """
    boxes = np.asarray(boxes_xywhr, dtype=np.float64).reshape(-1, 5)
    scores = np.asarray(scores, dtype=np.float64).reshape(-1)
    cls = np.zeros(len(boxes), dtype=np.int64) if agnostic else np.asarray(class_ids).astype(np.int64).reshape(-1)
    kept = [np.flatnonzero(cls == c)[suppress(boxes[cls == c], scores[cls == c], iou_threshold, kind, method)]
            for c in np.unique(cls)]
    if not kept:
        return np.zeros(0, dtype=np.int64)
    idx = np.concatenate(kept)
    idx = idx[np.argsort(-scores[idx], kind="stable")]
    return idx[:max_det].astype(np.int64)
