"""Shared 2D helpers for the image planners (``features``, ``sbconvnet``).

Everything here works on a boolean object mask ``(H, W)`` in pixel coordinates (x right, y down,
see :mod:`toolkit.geometry`): the outer contour and its outward normals, chords and rays through
the mask (sampled on the pixel grid), segment-vs-oriented-box intersection, a minor-axis grasp,
object height above the table from a depth image, and the lazy bridges to the segmentation
module and the model loader (so the planners import even while those modules are missing).
"""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from toolkit.errors import UserError
from toolkit.geometry import Grasp2D

__all__ = [
    "MaskShape",
    "mask_shape",
    "outer_contour",
    "contour_normals",
    "inside",
    "line_extents",
    "nearest_inside",
    "ray_first_exit",
    "segments_hit_boxes",
    "minor_axis_grasp",
    "object_height_m",
    "planner_object_mask",
    "load_predictor",
    "parse_model_source",
]

_SAMPLE_STEP_PX = 1.0


# --------------------------------------------------------------------------------------------
# mask shape


@dataclass(frozen=True)
class MaskShape:
    """Geometric parameters of an object mask (the paper's P_g, A_g, centroid).

    Attributes:
        mask: ``(H, W)`` bool, the largest connected component of the input.
        contour: ``(N, 2)`` float64 outer perimeter points (x, y), in order.
        area_px: enclosed area in pixels (pixel count of ``mask``).
        centroid: ``(2,)`` area centroid (x, y).
        perimeter_centroid: ``(2,)`` mean of the perimeter points.
        bbox_xyxy: ``(4,)`` float64 ``x0, y0, x1, y1`` of the mask pixels (inclusive).
        cov: ``(2, 2)`` covariance of the mask pixel coordinates (from central moments).
    """

    mask: np.ndarray
    contour: np.ndarray
    area_px: float
    centroid: np.ndarray
    perimeter_centroid: np.ndarray
    bbox_xyxy: np.ndarray
    cov: np.ndarray


def _bbox(mask_u8: np.ndarray) -> tuple[int, int, int, int]:
    """``x, y, w, h`` of the non-zero pixels (``w == 0`` when empty)."""
    import cv2

    return cv2.boundingRect(mask_u8)


def largest_component(mask: np.ndarray) -> np.ndarray:
    """The largest 8-connected component of a boolean mask ``(H, W)`` (all False if empty)."""
    import cv2

    m = np.ascontiguousarray(mask, dtype=bool)
    m8 = m.view(np.uint8)
    x, y, w, h = _bbox(m8)
    if w == 0:
        return m.copy()
    crop = m8[y:y + h, x:x + w]
    n, labels, stats, _ = cv2.connectedComponentsWithStats(crop, connectivity=8)
    out = np.zeros_like(m)
    if n <= 2:
        out[y:y + h, x:x + w] = crop.astype(bool)
        return out
    best = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    out[y:y + h, x:x + w] = labels == best
    return out


def outer_contour(mask: np.ndarray) -> np.ndarray:
    """``(N, 2)`` float64 outer contour of the largest blob: the centres ``(col + 0.5, row + 0.5)``
    of every boundary pixel, in order."""
    import cv2

    m = np.ascontiguousarray(mask, dtype=bool).view(np.uint8)
    x, y, w, h = _bbox(m)
    if w == 0:
        return np.zeros((0, 2))
    contours, _ = cv2.findContours(np.ascontiguousarray(m[y:y + h, x:x + w]), cv2.RETR_EXTERNAL,
                                   cv2.CHAIN_APPROX_NONE)
    if not contours:
        return np.zeros((0, 2))
    c = max(contours, key=cv2.contourArea)
    return c.reshape(-1, 2).astype(np.float64) + (x + 0.5, y + 0.5)  # pixel centres


def mask_shape(mask: np.ndarray | None, min_area_px: float = 20.0) -> MaskShape | None:
    """Perimeter, area and centroids of the mask's largest component; None if (nearly) empty.

    Works on the mask's bounding box (a few hundred microseconds for a Cornell object).

    Args:
        mask: ``(H, W)`` bool or None.
        min_area_px: smaller blobs count as a failed segmentation.
    """
    import cv2

    if mask is None:
        return None
    m = largest_component(mask)
    m8 = m.view(np.uint8)
    x, y, w, h = _bbox(m8)
    if w == 0:
        return None
    mom = cv2.moments(m8[y:y + h, x:x + w], binaryImage=True)
    area = float(mom["m00"])
    if area < min_area_px:
        return None
    centroid = np.array([mom["m10"] / area + x, mom["m01"] / area + y]) + 0.5
    cov = np.array([[mom["mu20"], mom["mu11"]], [mom["mu11"], mom["mu02"]]]) / area
    contour = outer_contour(m)
    pc = contour.mean(axis=0) if len(contour) else centroid
    bbox = np.array([x, y, x + w - 1, y + h - 1], dtype=np.float64)
    return MaskShape(m, contour, area, centroid, pc, bbox, cov)


def contour_normals(contour: np.ndarray, half_window: int = 3) -> np.ndarray:
    """Outward unit normals ``(N, 2)`` of a closed contour ``(N, 2)``.

    The tangent at point i is ``p[i + k] - p[i - k]`` (``k = half_window``, indices wrap), which
    smooths the pixel staircase; the normal is the tangent turned by 90 degrees, its sign chosen
    so that normals point away from the contour's centroid on average.
    """
    c = np.asarray(contour, dtype=np.float64)
    if len(c) < 3:
        return np.zeros_like(c)
    k = max(1, min(half_window, len(c) // 3))
    t = np.roll(c, -k, axis=0) - np.roll(c, k, axis=0)
    n = np.column_stack([t[:, 1], -t[:, 0]])
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    n = n / np.where(norm > 0, norm, 1.0)
    if np.sum(n * (c - c.mean(axis=0))) < 0:
        n = -n
    return n


# --------------------------------------------------------------------------------------------
# chords and rays on the pixel grid


def inside(mask: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Mask lookup of float points ``(..., 2)`` (x, y); outside the image is False."""
    h, w = mask.shape
    xi = np.floor(pts[..., 0]).astype(np.int64)
    yi = np.floor(pts[..., 1]).astype(np.int64)
    ok = (xi >= 0) & (xi < w) & (yi >= 0) & (yi < h)
    out = np.zeros(pts.shape[:-1], dtype=bool)
    out[ok] = mask[yi[ok], xi[ok]]
    return out


def _reach_px(mask_shape_: MaskShape, point: np.ndarray) -> float:
    x0, y0, x1, y1 = mask_shape_.bbox_xyxy
    corners = np.array([[x0, y0], [x1 + 1, y0], [x0, y1 + 1], [x1 + 1, y1 + 1]])
    return float(np.max(np.linalg.norm(corners - point, axis=1))) + 2.0


def line_extents(shape: MaskShape, point, directions, run: bool = False) -> np.ndarray:
    """Extent of the mask along lines through ``point``.

    For each direction ``u`` the line ``point + t u`` is sampled every pixel. The outer extent
    (default) is the first and last sample inside the mask: the span a parallel gripper closing
    along ``u`` from outside must cover. With ``run`` it is the unbroken run of inside samples
    containing ``point`` (the part of a non-convex object the point lies on). Both are widened
    by half a sample, so a one-pixel object has width 1.

    Args:
        shape: the mask's :class:`MaskShape`.
        point: ``(2,)`` (x, y) the lines pass through.
        directions: ``(A, 2)`` unit vectors.
        run: the run through ``point`` instead of the outer extent.

    Returns:
        ``(A, 2)`` float64 ``t_min, t_max`` in pixels; NaN rows where a line misses the mask (or,
        with ``run``, where ``point`` is outside it).
    """
    p = np.asarray(point, dtype=np.float64)
    u = np.asarray(directions, dtype=np.float64).reshape(-1, 2)
    n = int(math.ceil(_reach_px(shape, p) / _SAMPLE_STEP_PX))
    t = np.arange(-n, n + 1) * _SAMPLE_STEP_PX  # t[n] == 0
    pts = p[None, None, :] + t[None, :, None] * u[:, None, :]
    hit = inside(shape.mask, pts)
    half = _SAMPLE_STEP_PX / 2.0
    if run:
        ok = hit[:, n]
        right = ~hit[:, n:]
        left = ~hit[:, n::-1]
        hi = np.where(right.any(axis=1), n + np.argmax(right, axis=1) - 1, 2 * n)
        lo = np.where(left.any(axis=1), n - np.argmax(left, axis=1) + 1, 0)
        out = np.column_stack([t[lo] - half, t[hi] + half])
        out[~ok] = np.nan
        return out
    any_hit = hit.any(axis=1)
    first = np.argmax(hit, axis=1)
    last = hit.shape[1] - 1 - np.argmax(hit[:, ::-1], axis=1)
    out = np.column_stack([t[first] - half, t[last] + half])
    out[~any_hit] = np.nan
    return out


def nearest_inside(shape: MaskShape, point) -> np.ndarray:
    """``point`` if it lies on the mask, else the centre of the nearest mask pixel ``(2,)``."""
    p = np.asarray(point, dtype=np.float64)
    if inside(shape.mask, p[None])[0]:
        return p
    x0, y0, x1, y1 = (int(v) for v in shape.bbox_xyxy)
    ys, xs = np.nonzero(shape.mask[y0:y1 + 1, x0:x1 + 1])
    pix = np.column_stack([xs + x0 + 0.5, ys + y0 + 0.5])
    return pix[int(np.argmin(np.sum((pix - p) ** 2, axis=1)))]


def ray_first_exit(shape: MaskShape, start, direction, max_len_px: float | None = None):
    """Where a ray from ``start`` first leaves the mask after having entered it.

    The ray starts at an edge of the object (possibly a pixel outside it), enters the mask, and
    the first sample outside after that is the far perimeter point (the paper's point K).

    Args:
        shape: the mask's :class:`MaskShape`.
        start: ``(2,)`` ray origin (x, y).
        direction: ``(2,)`` unit vector.
        max_len_px: search length (default: across the mask's bounding box).

    Returns:
        ``(2,)`` float64 exit point, or None when the ray never enters the mask.
    """
    p = np.asarray(start, dtype=np.float64)
    u = np.asarray(direction, dtype=np.float64)
    reach = _reach_px(shape, p) if max_len_px is None else float(max_len_px)
    t = np.arange(0.0, reach + _SAMPLE_STEP_PX, _SAMPLE_STEP_PX)
    hit = inside(shape.mask, p[None] + t[:, None] * u[None])
    if not hit.any():
        return None
    first_in = int(np.argmax(hit))
    after = ~hit[first_in:]
    if not after.any():
        return p + (t[-1]) * u
    exit_idx = first_in + int(np.argmax(after))
    return p + (t[exit_idx] - _SAMPLE_STEP_PX / 2.0) * u


def segments_hit_boxes(a, b, boxes_corners) -> np.ndarray:
    """Whether segments ``a[i] -> b[i]`` intersect convex quads (separating-axis test).

    Args:
        a, b: ``(N, 2)`` segment end points.
        boxes_corners: ``(M, 4, 2)`` convex quadrilaterals (oriented boxes' corners).

    Returns:
        ``(N, M)`` bool, True where segment i touches box j.
    """
    a = np.asarray(a, dtype=np.float64).reshape(-1, 2)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 2)
    q = np.asarray(boxes_corners, dtype=np.float64).reshape(-1, 4, 2)
    n, m = len(a), len(q)
    if n == 0 or m == 0:
        return np.zeros((n, m), dtype=bool)
    seg = np.stack([a, b], axis=1)  # (N, 2, 2)
    edges = np.roll(q, -1, axis=1) - q  # (M, 4, 2)
    box_axes = np.stack([-edges[:, :, 1], edges[:, :, 0]], axis=-1)[:, :2]  # (M, 2, 2)
    d = b - a
    seg_axis = np.column_stack([-d[:, 1], d[:, 0]])  # (N, 2)
    separated = np.zeros((n, m), dtype=bool)
    # box axes: (M, 2 axes)
    ps = np.einsum("nkd,mad->nmak", seg, box_axes)  # (N, M, 2, 2 endpoints)
    pq = np.einsum("mkd,mad->mak", q, box_axes)  # (M, 2, 4)
    separated |= np.any((ps.max(-1) < pq.min(-1)[None]) | (ps.min(-1) > pq.max(-1)[None]), axis=-1)
    # segment axis
    ss = np.einsum("nkd,nd->nk", seg, seg_axis)  # (N, 2) (both equal)
    sq = np.einsum("mkd,nd->nmk", q, seg_axis)  # (N, M, 4)
    separated |= (sq.max(-1) < ss[:, :1]) | (sq.min(-1) > ss[:, :1])
    return ~separated


# --------------------------------------------------------------------------------------------
# simple grasps and measurements


def principal_axes(shape: MaskShape) -> tuple[np.ndarray, np.ndarray]:
    """Unit major and minor axes ``(2,)``, ``(2,)`` of the mask pixels (PCA of their coordinates)."""
    _, evecs = np.linalg.eigh(shape.cov)
    return evecs[:, 1], evecs[:, 0]


def minor_axis_grasp(shape: MaskShape, jaw_px: float, margin_px: float = 0.0, score: float = 1.0,
                     run: bool = False):
    """A grasp closing along the mask's minor axis through its centroid (the training-free base).

    Args:
        shape: the mask.
        jaw_px / margin_px / score: the grasp's height, opening margin and score.
        run: span only the stretch of object through the centre (a centroid off the object, as
            in a ring, first moves to the nearest object pixel) instead of the whole line.

    Returns:
        ``(Grasp2D, (2, 2) contacts)``; the centre is the midpoint of the chord, the opening its
        length plus ``margin_px``.
    """
    _, minor = principal_axes(shape)
    centre = nearest_inside(shape, shape.centroid) if run else shape.centroid
    ext = line_extents(shape, centre, minor[None], run)[0]
    if not np.all(np.isfinite(ext)):
        ext = np.array([-0.5, 0.5])
    p0 = centre + ext[0] * minor
    p1 = centre + ext[1] * minor
    return Grasp2D.from_contacts(p0, p1, height=jaw_px, margin_px=margin_px, score=score), np.stack([p0, p1])


def object_height_m(depth: np.ndarray | None, mask: np.ndarray, ring_px: int = 15,
                    top_percentile: float = 95.0) -> float | None:
    """Object height above the table from a depth (range) image, in metres.

    The table is a plane ``z = a x + b y + c`` fitted by least squares to the valid depth in a
    ring ``ring_px`` wide around the mask; the height is the ``top_percentile`` of
    ``plane - depth`` over the mask (the object's top relative to the table under it). Range vs
    z-depth differences are ignored (near-top-down camera).

    Args:
        depth: ``(H, W)`` float metres, or None.
        mask: ``(H, W)`` bool object mask.

    Returns:
        Height in metres (>= 0), or None without usable depth.
    """
    import cv2

    if depth is None:
        return None
    d = np.asarray(depth, dtype=np.float64)
    m = np.ascontiguousarray(mask, dtype=bool)
    if d.shape != m.shape or not m.any():
        return None
    x, y, w, h = _bbox(m.view(np.uint8))
    x0, y0 = max(0, x - ring_px), max(0, y - ring_px)
    x1, y1 = min(m.shape[1], x + w + ring_px), min(m.shape[0], y + h + ring_px)
    mc, dc = m[y0:y1, x0:x1], d[y0:y1, x0:x1]
    k = 2 * ring_px + 1
    dil = cv2.dilate(np.ascontiguousarray(mc).view(np.uint8), np.ones((k, k), np.uint8)).astype(bool)
    good = np.isfinite(dc) & (dc > 0)
    ring = dil & ~mc & good
    inside = mc & good
    if ring.sum() < 10 or inside.sum() < 5:
        return None
    ry, rx = np.nonzero(ring)
    A = np.column_stack([rx, ry, np.ones(len(rx))])
    coef, *_ = np.linalg.lstsq(A, dc[ring], rcond=None)
    oy, ox = np.nonzero(inside)
    plane = coef[0] * ox + coef[1] * oy + coef[2]
    return max(0.0, float(np.percentile(plane - dc[inside], top_percentile)))


# --------------------------------------------------------------------------------------------
# bridges to segmentation and models (lazy, cached)


def planner_object_mask(scene, config=None) -> tuple[np.ndarray | None, str, dict[str, Any]]:
    """Object mask of a Cornell scene via :func:`toolkit.segment.segment_image_mask`.

    Returns:
        ``(mask (H, W) bool or None, source, info)``; a failed segmentation gives ``None``
        with the reason in ``info["error"]`` (the planners then fall back as their papers say).
    """
    seg = importlib.import_module("toolkit.segment")
    try:
        s = seg.segment_image_mask(scene, config) if config is not None else seg.segment_image_mask(scene)
    except (UserError, ValueError, OSError) as exc:
        return None, "failed", {"error": str(exc)}
    mask = getattr(s, "mask", None)
    info = dict(getattr(s, "info", {}) or {})
    return (None if mask is None else np.asarray(mask, dtype=bool)), str(getattr(s, "source", "")), info


_PREDICTORS: dict[str, Any] = {}


def parse_model_source(source: str, prefixes: tuple[str, ...]) -> str | None:
    """The path of a ``model:PATH`` (or ``detector:PATH``) source; None for other sources."""
    for pre in prefixes:
        if source.startswith(pre + ":"):
            path = source[len(pre) + 1:].strip()
            if not path:
                raise UserError(f"source {source!r}: empty model path")
            return path
    return None


def load_predictor(path: str):
    """``toolkit.models.load(path)``, cached per path (a planner run loads each model once)."""
    if path not in _PREDICTORS:
        models = importlib.import_module("toolkit.models")
        _PREDICTORS[path] = models.load(path)
    return _PREDICTORS[path]


def clear_predictor_cache() -> None:
    """Forget loaded models (tests that monkeypatch the loader call this)."""
    _PREDICTORS.clear()


def unit(angle_rad: float) -> np.ndarray:
    """``(2,)`` unit vector at ``angle_rad`` in pixel coordinates."""
    return np.array([math.cos(angle_rad), math.sin(angle_rad)])
