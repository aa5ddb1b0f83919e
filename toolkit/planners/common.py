"""Shared 2D helpers for the image planners (``features``, ``sbconvnet``).

Everything here works on a boolean object mask ``(H, W)`` in pixel coordinates (x right, y down,
see :mod:`toolkit.geometry`): the outer contour and its outward normals, chords and rays through
the mask (sampled on the pixel grid), segment-vs-oriented-box intersection, a minor-axis grasp,
object height above the table from a depth image, and the lazy bridges to the segmentation
module and the model loader (so the planners import even while those modules are missing).
"""

from __future__ import annotations

import functools
import importlib
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from toolkit.errors import UserError
from toolkit.geometry import Grasp2D, angle_diff
from toolkit.models import DEFAULT_CONF

__all__ = [
    "MaskShape",
    "mask_shape",
    "outer_contour",
    "contour_normals",
    "inside",
    "line_extents",
    "nearest_inside",
    "piece_middle",
    "thickness_px",
    "thickness_bound_px",
    "at_least_thickness_share",
    "thick_core",
    "ray_first_exit",
    "segments_hit_boxes",
    "jaw_plates_hit",
    "off_mask_features",
    "minor_axis_grasp",
    "local_width_grasp",
    "square_to_sides",
    "hole_area_px",
    "crosses_hole",
    "line_runs",
    "object_height_m",
    "metres_to_px",
    "object_distance_m",
    "height_map_m",
    "top_face_mask",
    "without_flat_parts",
    "appendages_mask",
    "clear_of_appendages",
    "planning_mask",
    "planning_parts",
    "planner_object_mask",
    "load_predictor",
    "parse_model_source",
]

_SAMPLE_STEP_PX = 1.0
FLAT_TOP_TOL = 0.15  # top_face_mask: a top is flat when doubling its band adds at most this share
TOP_BAND_FLOOR_M = 0.008  # top_face_mask: the face's height band is never narrower (sensor noise)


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

    @functools.cached_property
    def boundary_xy(self) -> np.ndarray:
        """``(N, 2)`` centres (x, y) of the mask's boundary pixels, row by row: the mask pixels
        with a 4-neighbour off it (the outer outline and the holes'), found once per shape."""
        import cv2

        crop, x0, y0 = _padded_crop(self, 1)  # the ring of background makes every border exact
        c8 = crop.view(np.uint8)
        inner = cv2.erode(c8, cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3)))
        ys, xs = np.nonzero(c8 > inner)
        return np.column_stack([xs + (x0 - 0.5), ys + (y0 - 0.5)]).astype(np.float64)

    @functools.cached_property
    def max_inscribed_radius_px(self) -> float:
        """The largest disc inside the mask, its radius in pixels (the maximum of the mask's
        distance transform), computed once per shape.

        OpenCV's exact Euclidean transform (``DIST_MASK_PRECISE``, float32) is read back as the
        square root of the integer squared distance it stands for, so the value is the float64
        one of an exact transform (``scipy.ndimage.distance_transform_edt``), at a third of
        its cost. Past :data:`_EXACT_DT_MAX_PX` (float32 no longer tells the squared distance's
        integer) scipy's transform gives it."""
        import cv2

        crop = _padded_crop(self)[0]
        d32 = float(cv2.distanceTransform(crop.view(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE).max())
        if d32 <= _EXACT_DT_MAX_PX:
            return math.sqrt(round(d32 * d32))
        from scipy import ndimage

        return float(ndimage.distance_transform_edt(crop).max())


# float32 tells every integer squared distance apart below 2^22 (a radius of 2048 px)
_EXACT_DT_MAX_PX = 2000.0


def _bbox(mask_u8: np.ndarray) -> tuple[int, int, int, int]:
    """``x, y, w, h`` of the non-zero pixels (``w == 0`` when empty)."""
    import cv2

    return cv2.boundingRect(mask_u8)


def _largest_component_crop(mask: np.ndarray) -> tuple[np.ndarray, int, int] | None:
    """The largest 8-connected component of a boolean mask ``(H, W)`` on its own bounding box:
    ``(crop (h, w) uint8 0/1, x, y)`` with ``crop[r, c]`` the image's ``(y + r, x + c)``; None
    if the mask is empty."""
    import cv2

    m8 = np.ascontiguousarray(mask, dtype=bool).view(np.uint8)
    x, y, w, h = _bbox(m8)
    if w == 0:
        return None
    crop = m8[y:y + h, x:x + w]
    n, labels = cv2.connectedComponents(crop, connectivity=8)  # (its stats cost 3x the labels)
    if n <= 2:
        return crop.copy(), x, y
    best = 1 + int(np.argmax(np.bincount(labels.ravel(), minlength=n)[1:]))
    comp = (labels == best).view(np.uint8)
    bx, by, bw, bh = _bbox(comp)
    return comp[by:by + bh, bx:bx + bw].copy(), x + bx, y + by


def largest_component(mask: np.ndarray) -> np.ndarray:
    """The largest 8-connected component of a boolean mask ``(H, W)`` (all False if empty)."""
    out = np.zeros(np.shape(mask), dtype=bool)
    found = _largest_component_crop(mask)
    if found is not None:
        crop, x, y = found
        out[y:y + crop.shape[0], x:x + crop.shape[1]] = crop.view(bool)
    return out


def _crop_contour(crop_u8: np.ndarray, x: int, y: int) -> np.ndarray:
    """``(N, 2)`` float64 outer contour of the largest blob of a crop whose pixel ``(0, 0)`` is
    the image's ``(x, y)``: the image coordinates of its boundary pixels' centres, in order."""
    import cv2

    contours, _ = cv2.findContours(np.ascontiguousarray(crop_u8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return np.zeros((0, 2))
    c = max(contours, key=cv2.contourArea)
    return c.reshape(-1, 2).astype(np.float64) + (x + 0.5, y + 0.5)  # pixel centres


def outer_contour(mask: np.ndarray) -> np.ndarray:
    """``(N, 2)`` float64 outer contour of the largest blob: the centres ``(col + 0.5, row + 0.5)``
    of every boundary pixel, in order."""
    m = np.ascontiguousarray(mask, dtype=bool).view(np.uint8)
    x, y, w, h = _bbox(m)
    if w == 0:
        return np.zeros((0, 2))
    return _crop_contour(m[y:y + h, x:x + w], x, y)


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
    found = _largest_component_crop(mask)  # the bounding box of the component itself
    if found is None:
        return None
    crop, x, y = found
    h, w = crop.shape
    mom = cv2.moments(crop, binaryImage=True)
    area = float(mom["m00"])
    if area < min_area_px:
        return None
    m = np.zeros(np.shape(mask), dtype=bool)
    m[y:y + h, x:x + w] = crop.view(bool)
    centroid = np.array([mom["m10"] / area + x, mom["m01"] / area + y]) + 0.5
    cov = np.array([[mom["mu20"], mom["mu11"]], [mom["mu11"], mom["mu02"]]]) / area
    contour = _crop_contour(crop, x, y)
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
    return _inside_xy(mask, pts[..., 0], pts[..., 1])


def _inside_xy(mask: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """:func:`inside` of the points ``(xs[i], ys[i])`` (two arrays of one shape)."""
    h, w = mask.shape
    xf, yf = np.floor(xs), np.floor(ys)
    ok = (xf >= 0) & (xf < w) & (yf >= 0) & (yf < h)  # on the floats: NaN and inf are off
    if h == 0 or w == 0:
        return np.asarray(ok)  # all off
    # one gather on the flat mask; the points off it read pixel 0, then count as off
    with np.errstate(invalid="ignore"):  # (NaN's cast: the point is off already)
        flat = np.where(ok, yf.astype(np.intp) * w + xf.astype(np.intp), 0)
    return np.asarray(np.ascontiguousarray(mask, dtype=bool).reshape(-1)[flat] & ok)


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


def _padded_crop(shape: MaskShape, pad: int = 2) -> tuple[np.ndarray, int, int]:
    """The mask's bounding box with ``pad`` background pixels around it: ``(crop (h, w) bool,
    x0, y0)``, the crop's pixel ``(r, c)`` is the image's ``(y0 - pad + r, x0 - pad + c)``."""
    x0, y0, x1, y1 = (int(v) for v in shape.bbox_xyxy)
    crop = np.zeros((y1 - y0 + 1 + 2 * pad, x1 - x0 + 1 + 2 * pad), bool)
    crop[pad:-pad, pad:-pad] = shape.mask[y0:y1 + 1, x0:x1 + 1]
    return crop, x0, y0


def thickness_px(shape: MaskShape) -> float:
    """The object's thickest part in pixels: twice its largest inscribed radius (the maximum
    of the mask's distance transform, :attr:`MaskShape.max_inscribed_radius_px`)."""
    return 2.0 * shape.max_inscribed_radius_px


def thickness_bound_px(shape: MaskShape) -> float:
    """An upper bound on :func:`thickness_px` that needs no distance transform: a pixel at
    distance ``r`` from the background has an unbroken row and column of ``2 ceil(r) - 1``
    object pixels through it (so ``2 r <= min(w, h) + 1`` of the bounding box) and every pixel
    centre within ``r`` of it on the object (so ``area >= pi (r - sqrt(2) / 2)^2``)."""
    x0, y0, x1, y1 = shape.bbox_xyxy
    box = min(x1 - x0, y1 - y0) + 2.0  # (w, h) = (x1 - x0 + 1, y1 - y0 + 1)
    disc = 2.0 * math.sqrt(shape.area_px / math.pi) + math.sqrt(2.0)
    return float(min(box, disc)) + 1e-9


def at_least_thickness_share(shape: MaskShape, width_px: float, frac: float) -> bool:
    """``width_px >= frac * thickness_px(shape)``, measuring the thickness only when
    :func:`thickness_bound_px` does not already decide it."""
    return width_px >= frac * thickness_bound_px(shape) or width_px >= frac * thickness_px(shape)


def thick_core(shape: MaskShape, frac: float = 0.5) -> np.ndarray:
    """``(H, W)`` bool: the mask opened by a disc of radius ``frac`` x its largest inscribed
    radius: its bodies (a goggles' lenses) without the parts thinner than ``frac`` of the
    thickest part (a strap, a bridge, a cord). Not tuned: 0.5 keeps every part at least half as
    thick as the thickest, so a body's centroid is its own."""
    import cv2

    pad = 2
    crop, x0, y0 = _padded_crop(shape, pad)
    r = int(round(frac * 0.5 * thickness_px(shape)))
    c8 = crop.astype(np.uint8)
    if r >= 1:
        c8 = cv2.morphologyEx(c8, cv2.MORPH_OPEN, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1)))
    out = np.zeros_like(shape.mask, dtype=bool)
    h, w = crop.shape
    out[y0:y0 + h - 2 * pad, x0:x0 + w - 2 * pad] = c8[pad:-pad, pad:-pad].astype(bool)
    return out


def piece_middle(shape: MaskShape, point) -> np.ndarray:
    """The middle of the piece of object nearest ``point`` ``(2,)``: ``point`` itself when it
    lies on the mask, else the nearest object pixel moved, along the line from ``point``
    through it, to the middle of the object's run there (a ring's wall, a strap, a bridge)."""
    p = np.asarray(point, dtype=np.float64)
    q = nearest_inside(shape, p)
    d = q - p
    n = float(np.hypot(d[0], d[1]))
    if n == 0.0:
        return q
    u = d / n
    ext = line_runs(shape, q[None], u[None], _reach_px(shape, q))[0]
    if not np.all(np.isfinite(ext)):
        return q
    return q + u * (ext[0] + ext[1]) / 2.0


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


_RUN_FIRST_SAMPLES = 24  # line_runs' first pass on lines over twice as long, samples each way (speed only)


def line_runs(shape: MaskShape, points, directions, reach_px: float) -> np.ndarray:
    """Unbroken run of object along ``points[i] + t directions[i]`` through each point.

    The vectorised form of :func:`line_extents` with ``run=True`` for many points at once.

    Args:
        shape: the mask's :class:`MaskShape`.
        points: ``(N, 2)`` (x, y), each on the mask.
        directions: ``(N, 2)`` unit vectors.
        reach_px: half-length of the sampled lines.

    Returns:
        ``(N, 2)`` float64 ``t_min, t_max`` (widened by half a sample); NaN rows where a point is
        off the mask.
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    u = np.asarray(directions, dtype=np.float64).reshape(-1, 2)
    n = max(int(math.ceil(reach_px / _SAMPLE_STEP_PX)), 0)
    if len(p) == 1:  # one line: walked sample by sample (the same samples, a tenth of the cost)
        return np.array([_walked_run(shape.mask, p[0], u[0], n)])
    # long lines are sampled near the points first; only the runs that reach that far are
    # sampled again to the full reach (the samples are the same, so are the runs)
    n0 = _RUN_FIRST_SAMPLES if n > 2 * _RUN_FIRST_SAMPLES else n
    left, right, on = _run_samples(shape.mask, p, u, n0)
    longer = on & ((left == n0) | (right == n0)) if n0 < n else np.zeros(len(p), dtype=bool)
    if longer.any():
        left[longer], right[longer], _ = _run_samples(shape.mask, p[longer], u[longer], n)
    half = _SAMPLE_STEP_PX / 2.0
    out = np.empty((len(p), 2))
    out[:, 0] = -left * _SAMPLE_STEP_PX - half
    out[:, 1] = right * _SAMPLE_STEP_PX + half
    out[~on] = np.nan
    return out


def _walked_run(mask: np.ndarray, p: np.ndarray, u: np.ndarray, n: int) -> tuple[float, float]:
    """:func:`line_runs` of the one line ``p + k u step`` (``k = -n .. n``), walked outwards from
    ``k = 0`` in scalars: each sample's coordinates are the same float64 operations as the
    vectorised form's, so the run is the same."""
    h, w = mask.shape
    px, py, ux, uy = float(p[0]), float(p[1]), float(u[0]), float(u[1])

    def on(k: int) -> bool:
        t = k * _SAMPLE_STEP_PX
        x, y = px + t * ux, py + t * uy
        if not (math.isfinite(x) and math.isfinite(y)):
            return False
        xi, yi = math.floor(x), math.floor(y)
        return 0 <= xi < w and 0 <= yi < h and bool(mask[yi, xi])

    if not on(0):
        return math.nan, math.nan
    right = 0
    while right < n and on(right + 1):
        right += 1
    left = 0
    while left < n and on(-(left + 1)):
        left += 1
    half = _SAMPLE_STEP_PX / 2.0
    return -left * _SAMPLE_STEP_PX - half, right * _SAMPLE_STEP_PX + half


def _run_samples(mask: np.ndarray, p: np.ndarray, u: np.ndarray, n: int):
    """Along ``p[i] + k u[i] step`` for ``k = -n .. n``: ``(left (N,), right (N,), on (N,))``,
    the numbers of consecutive object samples each side of ``k = 0`` (``n`` when the run reaches
    the end) and whether sample 0 is on the object."""
    t = np.arange(-n, n + 1) * _SAMPLE_STEP_PX
    hit = _inside_xy(mask, p[:, :1] + t * u[:, :1], p[:, 1:] + t * u[:, 1:])  # (N, 2n + 1)
    # off the object, with an off sample past each end: the first off sample from sample 0
    # outwards is always found
    off = np.ones((len(p), 2 * n + 3), dtype=bool)
    np.logical_not(hit, out=off[:, 1:-1])
    return np.argmax(off[:, n::-1], axis=1), np.argmax(off[:, n + 2:], axis=1), hit[:, n].copy()


def jaw_plates_hit(a, b, u, boxes_corners, jaw_px: float, margin_px: float) -> np.ndarray:
    """Whether the jaws of grasps with contacts ``a[i]``, ``b[i]`` touch any of the boxes.

    Each jaw's plate lies across the closing direction ``u[i]``, ``jaw_px`` long, half the
    margin beyond its contact, where :meth:`Grasp2D.from_contacts` puts it.

    Args:
        a, b: ``(N, 2)`` contacts; u: ``(N, 2)`` unit closing directions (``a -> b``).
        boxes_corners: ``(M, 4, 2)`` convex quads (obstacles' corners).
        jaw_px / margin_px: the jaw's length and the opening's margin, px.

    Returns:
        ``(N,)`` bool.
    """
    plates, across = _jaw_plates(a, b, u, margin_px)
    hit = np.zeros(len(across), dtype=bool)
    if len(boxes_corners) == 0:
        return hit
    half_jaw = 0.5 * jaw_px * across
    for end in plates:
        hit |= segments_hit_boxes(end - half_jaw, end + half_jaw, boxes_corners).any(axis=1)
    return hit


def _jaw_plates(a, b, u, margin_px: float) -> tuple[tuple[np.ndarray, np.ndarray], np.ndarray]:
    """Where a top-down gripper's two jaw plates come down for contacts ``a``, ``b`` (``(N, 2)``)
    closing along ``u``: their centres, half the margin beyond each contact (where
    :meth:`Grasp2D.from_contacts` puts the jaws), and the ``(N, 2)`` unit direction across the
    closing one along which each plate lies."""
    a = np.asarray(a, np.float64).reshape(-1, 2)
    b = np.asarray(b, np.float64).reshape(-1, 2)
    u = np.asarray(u, np.float64).reshape(-1, 2)
    return (a - 0.5 * margin_px * u, b + 0.5 * margin_px * u), np.column_stack([-u[:, 1], u[:, 0]])


def jaw_plates_on_mask(a, b, u, mask: np.ndarray, jaw_px: float, margin_px: float) -> np.ndarray:
    """The share of the jaws' plates that lies on the mask, the larger of the two plates'.

    A top-down jaw comes down half the margin beyond its contact, across the closing direction,
    ``jaw_px`` long (where :func:`jaw_plates_hit` places it); where it lands on the object itself
    (a goggles' lens beside the bridge the jaws would close on) the grasp cannot be made.

    Args:
        a, b: ``(N, 2)`` contacts; u: ``(N, 2)`` unit closing directions (``a -> b``).
        mask: ``(H, W)`` bool object mask (the part the gripper meets from above).
        jaw_px / margin_px: the jaw's length and the opening's margin, px.

    Returns:
        ``(N,)`` float in [0, 1], sampled every pixel along each plate (off the image: clear).
    """
    plates, across = _jaw_plates(a, b, u, margin_px)
    m = np.asarray(mask, dtype=bool)
    t = np.linspace(-0.5 * jaw_px, 0.5 * jaw_px, max(2, int(math.ceil(jaw_px)) + 1))
    share = np.zeros(len(across))
    for end in plates:
        on = inside(m, end[:, None, :] + t[None, :, None] * across[:, None, :])
        share = np.maximum(share, on.mean(axis=1))
    return share


def off_mask_features(whole: np.ndarray, mask: np.ndarray) -> list:
    """The labeller's edge and corner boxes (:func:`toolkit.labels.edges.extract_features`) of
    ``whole`` (``(H, W)`` bool: the object before its top face was cut) whose centre lies off
    ``mask`` (the face planned on): a handle's sides and the corners where it meets the body.
    The jaws of a grasp on the face must stay clear of them."""
    from toolkit.labels.edges import extract_features

    if whole is None or not np.any(whole):
        return []
    h, w = mask.shape
    out = []
    for f in extract_features(np.asarray(whole, dtype=bool)):
        x, y = int(round(f.cx)), int(round(f.cy))
        if not (0 <= y < h and 0 <= x < w and mask[y, x]):
            out.append(f)
    return out


def hole_area_px(shape: MaskShape) -> float:
    """Pixels inside the mask's outer contour that are not on the mask (its holes)."""
    import cv2

    x0, y0, x1, y1 = (int(v) for v in shape.bbox_xyxy)
    if len(shape.contour) == 0:
        return 0.0
    outline = (shape.contour - (x0 + 0.5, y0 + 0.5)).astype(np.int32)  # the crop's pixels, exactly
    filled = np.zeros((y1 - y0 + 1, x1 - x0 + 1), np.uint8)
    cv2.drawContours(filled, [outline[:, None, :]], -1, 1, thickness=cv2.FILLED)
    return float(np.count_nonzero(filled)) - shape.area_px


def crosses_hole(shape: MaskShape, p0, p1, min_gap_px: float = 3.0) -> bool:
    """Whether the segment ``p0 -> p1`` leaves the mask for at least ``min_gap_px`` between its
    ends (a grasp closing across a hole or a gap, not on one piece).

    The segment is sampled every pixel, a pixel in from each end (the contacts lie on the
    outline); a run of off-mask samples at least ``min_gap_px`` long is a gap.
    """
    a = np.asarray(p0, dtype=np.float64)
    b = np.asarray(p1, dtype=np.float64)
    length = float(np.linalg.norm(b - a))
    if length <= 2.0 + min_gap_px:
        return False
    t = np.arange(1.0, length - 1.0 + 1e-9, _SAMPLE_STEP_PX) / length
    off = ~inside(shape.mask, a[None] + t[:, None] * (b - a)[None])
    if not off.any():
        return False
    # longest run of consecutive off-mask samples
    d = np.diff(np.concatenate([[0], off.astype(np.int8), [0]]))
    runs = np.flatnonzero(d == -1) - np.flatnonzero(d == 1)
    return bool(runs.max() * _SAMPLE_STEP_PX >= min_gap_px)


def square_to_sides(shape: MaskShape, p0, p1, max_turn_rad: float, jaw_px: float = 20.0,
                    step_rad: float = math.radians(3.0), reach_px: float | None = None):
    """Turn a contact pair square to the sides it meets, by at most ``max_turn_rad``.

    A parallel jaw closing obliquely on two sides slides until its jaws lie square to them:
    the grasp it ends in closes along the part's local width. The chords are the unbroken run
    of object through the pair's midpoint (the part the grasp is on) along directions within
    ``+-max_turn_rad`` of ``p1 - p0`` every ``step_rad``; the shortest (ties within half a
    pixel: the least turn) is then set square to the outline where its jaws meet it (the normal
    of both sides' outline over ``jaw_px``, as in :func:`local_width_grasp`). The new contacts
    are that chord's ends, its midpoint the new centre.

    Args:
        shape: the mask's :class:`MaskShape`.
        p0, p1: ``(2,)`` contact points (x, y).
        max_turn_rad: largest turn of the closing direction (0 keeps the pair).
        jaw_px: the jaw's size along the sides (the outline stretch fitted).
        step_rad: angular step of the chord search.
        reach_px: half-length of the sampled chords (default: across the bounding box).

    Returns:
        ``(q0 (2,), q1 (2,), turn_rad)``; the input pair (turn 0) when it is square already
        (within half a degree), the midpoint is off the mask, the pair is degenerate or
        ``max_turn_rad`` is 0.
    """
    a = np.asarray(p0, dtype=np.float64)
    b = np.asarray(p1, dtype=np.float64)
    d = b - a
    if max_turn_rad <= 0 or float(np.hypot(d[0], d[1])) <= 0:
        return a, b, 0.0
    centre = (a + b) / 2.0
    a0 = math.atan2(d[1], d[0])
    k = int(math.floor(max_turn_rad / step_rad + 1e-9))
    turns = np.arange(-k, k + 1) * step_rad
    u = np.column_stack([np.cos(a0 + turns), np.sin(a0 + turns)])
    reach = _reach_px(shape, centre) if reach_px is None else float(reach_px)
    ext = line_runs(shape, np.repeat(centre[None], len(turns), axis=0), u, reach)
    width = ext[:, 1] - ext[:, 0]
    if not np.isfinite(width).any():
        return a, b, 0.0
    w = np.where(np.isfinite(width), width, np.inf)
    cand = np.flatnonzero(w <= w.min() + 0.5)
    j = int(cand[np.argmin(np.abs(turns[cand]))])
    mid = centre + u[j] * (ext[j, 0] + ext[j, 1]) / 2.0
    uk = _across_sides(shape, mid, u[j], float(width[j]), jaw_px, shape.boundary_xy)
    turn = math.remainder(math.atan2(uk[1], uk[0]) - a0, math.pi)
    if abs(turn) > max_turn_rad + 1e-9:
        uk, turn = u[j], float(turns[j])
    ek = line_runs(shape, mid[None], uk[None], reach)[0]
    if not np.all(np.isfinite(ek)):
        uk, ek, turn, mid = u[j], ext[j] - (ext[j, 0] + ext[j, 1]) / 2.0, float(turns[j]), mid
    if abs(turn) < math.radians(0.5):  # square already: the pair as it was
        return a, b, 0.0
    return mid + ek[0] * uk, mid + ek[1] * uk, float(turn)


def _across_sides(shape: MaskShape, centre, u, width: float, jaw_px: float,
                  outline: np.ndarray | None = None) -> np.ndarray:
    """The closing direction ``(2,)`` perpendicular to the outline where the jaws meet it.

    The outline points within ``jaw_px / 2`` along the part of each contact (``centre -+ u
    width / 2``) are fitted with one direction (PCA of both sides, each centred on its own
    mean); the closing direction is its normal, signed like ``u``. Keeps ``u`` when a side has
    fewer than 3 outline points. ``outline``: ``(N, 2)`` points to use instead of the outer
    contour (:attr:`MaskShape.boundary_xy`, which has the holes' outlines too).
    """
    c = shape.contour if outline is None else outline
    v = np.array([-u[1], u[0]])
    half = max(jaw_px / 2.0, 2.0)
    sides = []
    for sgn in (-1.0, 1.0):
        contact = centre + sgn * u * (width / 2.0)
        rel = c - contact
        sel = (np.abs(rel @ v) <= half) & (np.abs(rel @ u) <= 3.0)
        if np.count_nonzero(sel) < 3:
            return np.asarray(u, dtype=np.float64)
        pts = c[sel]
        sides.append(pts - pts.sum(axis=0) / len(pts))  # (the mean)
    allp = np.concatenate(sides)
    _, vecs = np.linalg.eigh(allp.T @ allp)
    t = vecs[:, 1]
    n = np.array([-t[1], t[0]])
    return n if float(n @ u) >= 0 else -n


def _middle_of_part(centre: np.ndarray, v: np.ndarray, width: np.ndarray, good: np.ndarray,
                    k: int, tol: float) -> int:
    """Index of the candidate nearest the middle of candidate ``k``'s part.

    The part: graspable candidates whose width is within ``tol`` of ``width[k]``, lying on
    ``k``'s axis (within half its width of the line through ``centre[k]`` along ``v[k]``), and
    chained to ``k`` along it with gaps of at most ``max(width[k], 10)`` px.
    """
    rel = centre - centre[k]
    along = rel @ v[k]
    off = np.abs(rel @ np.array([-v[k][1], v[k][0]]))
    with np.errstate(invalid="ignore"):
        member = good & (np.abs(width / width[k] - 1.0) <= tol) & (off <= width[k] / 2.0)
    idx = np.flatnonzero(member)
    if len(idx) <= 1:
        return k
    order = idx[np.argsort(along[idx])]
    pos = along[order]
    gap = max(float(width[k]), 10.0)
    at = int(np.flatnonzero(order == k)[0])
    lo = at
    while lo > 0 and pos[lo] - pos[lo - 1] <= gap:
        lo -= 1
    hi = at
    while hi < len(pos) - 1 and pos[hi + 1] - pos[hi] <= gap:
        hi += 1
    middle = 0.5 * (pos[lo] + pos[hi])
    part = order[lo:hi + 1]
    return int(part[np.argmin(np.abs(along[part] - middle))])


def local_width_grasp(shape: MaskShape, reach_px: float, jaw_px: float, margin_px: float = 0.0,
                      min_width_px: float = 4.0, width_weight: float = 1.0,
                      parallel_tol: float = 0.25, max_candidates: int = 100, score: float = 1.0,
                      min_width_frac: float = 0.25):
    """A grasp across the narrowest graspable part near the centre (the local-width base).

    Candidates are the ridge of the mask's distance transform (the medial axis: every point
    as far from two opposite sides); at each, the closing direction points to the nearest
    outline pixel (across the part), and the chord along it is the part's local width. A
    candidate is graspable when the chord is at least ``min_width_px`` and, with
    ``margin_px``, within ``reach_px``, and the jaws meet parallel sides: the chords
    ``jaw_px / 2`` either side along the part are within ``parallel_tol`` of its width (not a
    tip, a corner or a strap's end), and not thinner than ``min_width_frac`` of the object's
    thickest part (a strap or a cord beside a body). Among graspable candidates the cost
    ``|centre - centroid| / sqrt(area) + width_weight * width / reach`` picks the part: near the
    centre of mass, the narrower part preferred (a brush's handle over its head, a bar across
    rather than along); the grasp is then moved to the middle of that part (the stretch of
    graspable candidates of about the same width along it: the middle of a handle, not its end
    at the neck). Without a graspable candidate the minor-axis grasp is returned.

    Args:
        shape: the mask.
        reach_px: the gripper's largest opening in pixels.
        jaw_px / margin_px / score: the grasp's height, opening margin and score.
        min_width_px: narrower chords are not graspable (mask noise).
        min_width_frac: chords narrower than this share of the thickest part are not graspable.
        width_weight: weight of the width term in the cost.
        parallel_tol: relative width change allowed over the jaw.
        max_candidates: ridge points examined (evenly subsampled).

    Returns:
        ``(Grasp2D, (2, 2) contacts, info)``; ``info["rule"]`` is ``local_width`` or
        ``minor_axis`` (fallback).
    """
    from scipy import ndimage

    pad = 2
    crop, x0, y0 = _padded_crop(shape, pad)
    dt, idx = ndimage.distance_transform_edt(crop, return_indices=True)
    c = dt[1:-1, 1:-1]
    ridge = (c > 0) & (((c >= dt[1:-1, :-2]) & (c >= dt[1:-1, 2:]))
                       | ((c >= dt[:-2, 1:-1]) & (c >= dt[2:, 1:-1])))
    ridge &= c >= max(min_width_px / 2.0, 1.0)
    ry, rx = np.nonzero(ridge)
    info: dict[str, Any] = {"rule": "minor_axis", "n_candidates": int(len(ry))}
    if len(ry):
        if len(ry) > max_candidates:
            keep = np.linspace(0, len(ry) - 1, max_candidates).round().astype(np.int64)
            ry, rx = ry[keep], rx[keep]
        ry1, rx1 = ry + 1, rx + 1  # into the padded crop
        near = np.stack([idx[1][ry1, rx1], idx[0][ry1, rx1]], axis=1).astype(np.float64)
        pts = np.stack([rx1, ry1], axis=1).astype(np.float64)
        d = near - pts
        norm = np.linalg.norm(d, axis=1)
        ok = norm > 0
        u = d[ok] / norm[ok, None]
        p = pts[ok] + (x0 - pad + 0.5, y0 - pad + 0.5)
        # the nearest outline pixel gives the direction to a few degrees (pixel grid): turn it
        # to the shortest chord within +-12 degrees (across the part)
        ang0 = np.arctan2(u[:, 1], u[:, 0])
        turns = np.radians(np.arange(-12.0, 12.1, 3.0))
        ang = ang0[:, None] + turns[None, :]
        uu = np.stack([np.cos(ang), np.sin(ang)], axis=-1).reshape(-1, 2)
        e = line_runs(shape, np.repeat(p, len(turns), axis=0), uu, reach_px + 2.0 * jaw_px)
        wk = (e[:, 1] - e[:, 0]).reshape(len(p), len(turns))
        best = np.argmin(np.where(np.isfinite(wk), wk, np.inf), axis=1)
        a_best = ang[np.arange(len(p)), best]
        u = np.column_stack([np.cos(a_best), np.sin(a_best)])
        ext = line_runs(shape, p, u, reach_px + 2.0 * jaw_px)
        width = ext[:, 1] - ext[:, 0]
        centre = p + u * ((ext[:, 0] + ext[:, 1]) / 2.0)[:, None]
        v = np.column_stack([-u[:, 1], u[:, 0]])
        side = []
        for sgn in (-1.0, 1.0):
            q = centre + sgn * (jaw_px / 2.0) * v
            e = line_runs(shape, q, u, reach_px + 2.0 * jaw_px)
            side.append(e[:, 1] - e[:, 0])
        side = np.stack(side, axis=1)
        with np.errstate(invalid="ignore"):
            parallel = np.all(np.abs(side / width[:, None] - 1.0) <= parallel_tol, axis=1)
            thick = 2.0 * float(dt.max())  # the object's thickest part
            good = (np.isfinite(width) & (width >= max(min_width_px, min_width_frac * thick))
                    & (width + margin_px <= reach_px) & parallel)
        if np.any(good):
            cost = (np.linalg.norm(centre - shape.centroid, axis=1) / math.sqrt(shape.area_px)
                    + width_weight * width / reach_px)
            k = _middle_of_part(centre, v, width, good, int(np.argmin(np.where(good, cost, np.inf))),
                                parallel_tol)
            uk = _across_sides(shape, centre[k], u[k], width[k], jaw_px)
            ek = line_runs(shape, centre[k][None], uk[None], reach_px + 2.0 * jaw_px)[0]
            if np.all(np.isfinite(ek)):
                centre_k, width_k = centre[k] + uk * (ek[0] + ek[1]) / 2.0, float(ek[1] - ek[0])
            else:
                uk, centre_k, width_k = u[k], centre[k], float(width[k])
            p0 = centre_k - uk * (width_k / 2.0)
            p1 = centre_k + uk * (width_k / 2.0)
            info.update(rule="local_width", width_px=width_k, n_graspable=int(good.sum()))
            g = Grasp2D.from_contacts(p0, p1, height=jaw_px, margin_px=margin_px, score=score)
            return g, np.stack([p0, p1]), info
    g, contacts = minor_axis_grasp(shape, jaw_px, margin_px, score)
    return g, contacts, info


def metres_to_px(length_m: float, focal_px: float, distance_m: float) -> float:
    """A length of ``length_m`` metres facing the camera at ``distance_m``, in pixels (eq. 9 of
    the features paper: ``d_max = m f / d``; the pinhole scale ``f / Z``)."""
    if distance_m <= 0 or focal_px <= 0:
        raise ValueError(f"need focal_px > 0 and distance_m > 0, got {focal_px}, {distance_m}")
    return float(length_m) * float(focal_px) / float(distance_m)


def length_px(value_px: float | None, value_m: float, focal_px: float, distance_m: float) -> float:
    """A gripper length in pixels: ``value_px`` when set (a pixel override), else ``value_m``
    metres at ``distance_m`` (:func:`metres_to_px`)."""
    return float(value_px) if value_px is not None else metres_to_px(value_m, focal_px, distance_m)


def object_distance_m(table_distance_m: float, height_m: float | None) -> float:
    """The camera's distance to the object's top, in metres: the camera-to-table distance less
    the object's height above the table (at least a tenth of the table distance).

    The height comes from the depth *relative* to the table around the object
    (:func:`object_height_m`), so it holds for a range image (Cornell's ``d.tiff``: distances
    from the cloud's origin, not along the optical axis) as well as for a z image; the range
    values themselves are never used as a distance.
    """
    h = float(height_m) if height_m is not None else 0.0
    return max(float(table_distance_m) - h, 0.1 * float(table_distance_m))


def height_map_m(depth: np.ndarray | None, mask: np.ndarray, ring_px: int = 15):
    """Height above the table of the mask's pixels, in metres, around the mask's bounding box.

    The table is a plane ``z = a x + b y + c`` fitted by least squares to the valid depth in a
    ring ``ring_px`` wide around the mask; the height is ``plane - depth`` (the object relative
    to the table under it, so range vs z-depth differences cancel to first order).

    Args:
        depth: ``(H, W)`` float metres, or None.
        mask: ``(H, W)`` bool object mask.

    Returns:
        ``((y0, y1, x0, x1), height (h, w) float64 with NaN off the mask or without depth)``, or
        None without usable depth.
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
    inside_ = mc & good
    if ring.sum() < 10 or inside_.sum() < 5:
        return None
    ry, rx = np.nonzero(ring)
    A = np.column_stack([rx, ry, np.ones(len(rx))])
    coef, *_ = np.linalg.lstsq(A, dc[ring], rcond=None)
    yy, xx = np.mgrid[0:y1 - y0, 0:x1 - x0]
    plane = coef[0] * xx + coef[1] * yy + coef[2]
    return (y0, y1, x0, x1), np.where(inside_, plane - dc, np.nan)


def object_height_m(depth: np.ndarray | None, mask: np.ndarray, ring_px: int = 15,
                    top_percentile: float = 95.0) -> float | None:
    """Object height above the table from a depth (range) image, in metres.

    The ``top_percentile`` of :func:`height_map_m` over the mask (the object's top relative to
    the table under it).

    Args:
        depth: ``(H, W)`` float metres, or None.
        mask: ``(H, W)`` bool object mask.

    Returns:
        Height in metres (>= 0), or None without usable depth.
    """
    hm = height_map_m(depth, mask, ring_px)
    if hm is None:
        return None
    vals = hm[1][np.isfinite(hm[1])]
    return max(0.0, float(np.percentile(vals, top_percentile)))


def top_face_mask(depth: np.ndarray | None, mask: np.ndarray, tall_min_m: float = 0.05,
                  band_frac: float = 0.1, min_area_frac: float = 0.3,
                  open_tops: bool = True) -> tuple[np.ndarray, dict]:
    """The face of a tall object that a hand coming from above meets.

    A tall object seen in perspective shows its side faces too, but a top-down grasp closes
    across its top. Where the object's height (:func:`object_height_m`) is at least
    ``tall_min_m``, the top face is the mask where the height is within ``band_frac`` of the top
    (at least ``TOP_BAND_FLOOR_M``, about 3 sigma of a Kinect's depth noise at 0.7 m; largest
    component, holes filled: an open cup's rim gives its opening). It replaces the
    mask when it covers at least ``min_area_frac`` of it (a bottle's neck does not: the hand
    takes the body), and only for a flat top: doubling the band adds at most ``FLAT_TOP_TOL`` of
    the face (a box's top ends in an edge, a lying can's does not). With ``open_tops`` both bands
    are compared filled: an open cup's or glass's inner wall, which a wider band reaches, lies
    within its filled rim, so the rim is its top face, as a top-down hand meets it (without,
    the inner wall makes an open top not flat and the whole mask is kept).

    Args:
        depth: ``(H, W)`` float metres, or None.
        mask: ``(H, W)`` bool object mask.
        tall_min_m / band_frac / min_area_frac: see above.
        open_tops: compare the bands filled (the planners' ``open_tops``, on for both:
            sbconvnet's since it clears appendages).

    Returns:
        ``(mask (H, W) bool, info)`` with ``tall``, ``height_m``, ``flat_top`` and, when cut,
        ``top_area_frac`` and ``cut``.
    """
    import cv2

    m = np.asarray(mask, dtype=bool)
    hm = height_map_m(depth, m)
    if hm is None:
        return m, {"tall": False, "height_m": None}
    (y0, y1, x0, x1), hc = hm
    vals = hc[np.isfinite(hc)]
    top = max(0.0, float(np.percentile(vals, 95.0)))
    info: dict[str, Any] = {"tall": top >= tall_min_m, "height_m": top}
    if top < tall_min_m:
        return m, info
    band = max(band_frac * top, TOP_BAND_FLOOR_M)
    info["band_m"] = band
    hv = np.nan_to_num(hc, nan=-1.0)

    def filled_face(band_m: float) -> np.ndarray:
        """(H, W) bool: the largest component of the mask within ``band_m`` of the top, holes filled."""
        face = cv2.morphologyEx((hv >= top - band_m).astype(np.uint8), cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8)) > 0
        full = np.zeros_like(m)
        full[y0:y1, x0:x1] = face & m[y0:y1, x0:x1]
        full = largest_component(full)
        contours, _ = cv2.findContours(full.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        filled = np.zeros(m.shape, np.uint8)
        if contours:
            cv2.drawContours(filled, contours, -1, 1, thickness=cv2.FILLED)
        return filled.astype(bool) & m | full

    # a flat top ends in an edge: twice the band adds only the sides' top strip. A rounded top
    # (a bottle or a can lying down, a shoe) keeps widening, and the whole mask is its grasp.
    if open_tops:
        face_mask = filled_face(band)
        n1, n2 = int(face_mask.sum()), int(filled_face(2.0 * band).sum())
    else:
        n1, n2 = int((hv >= top - band).sum()), int((hv >= top - 2.0 * band).sum())
    info["flat_top"] = bool(n2 <= (1.0 + FLAT_TOP_TOL) * max(n1, 1))
    if not info["flat_top"]:
        return m, info
    if not open_tops:
        face_mask = filled_face(band)
    frac = float(face_mask.sum()) / max(float(m.sum()), 1.0)
    info["top_area_frac"] = frac
    if frac < min_area_frac:
        return m, info
    info["cut"] = True
    return face_mask, info


def without_flat_parts(depth: np.ndarray | None, mask: np.ndarray, height_frac: float = 0.3,
                       flat_max_m: float = 0.006, min_object_m: float = 0.015,
                       reach_m: float = 0.02, keep_m: float = 0.005,
                       px_per_m: float = 580.0 / 0.7) -> tuple[np.ndarray, dict]:
    """The mask less its flat appendages: a strap, a cord or a cable lying on the table.

    A gripper coming from above closes on an object's raised body; a strap a few millimetres
    thick lying beside it is no grasp (it folds, and the jaws would meet the table), and a
    planner that sees it as part of the object grasps it, or across the loop it makes onto the
    body. A pixel lies flat where its height above the table (:func:`height_map_m`, 5 x 5
    median) is at most ``flat_max_m`` and below ``height_frac`` of the object's height (its
    95th percentile); pixels without depth never do. The flat part and the raised body are
    each opened (5 x 5, so depth noise makes neither; a flat part must be about 5 px wide, a
    strap, not a thin cable), and a flat part (8-connected) is dropped when it reaches more
    than ``reach_m`` beyond the body's ``keep_m`` surround, counted in 8-connected pixel
    steps through the mask (a strap loops away from the body, while the foot of a side face
    seen in perspective, a shoe's sole or a bowl's floor lie along it and stay, as does every
    flat pixel within ``keep_m`` of the body, the body's own edge). Only objects at least
    ``min_object_m`` tall are cut (a flat object, a pen lying down, has no raised body), and
    never so that the body keeps less than half of the mask. The lengths come from the object
    sizes they separate (synthetic straps are 3 mm thick and reach 5-9 cm; a Kinect's depth
    noise is about 2-3 mm a pixel); on the Cornell sample no mask is cut.

    Args:
        depth: ``(H, W)`` float metres, or None (the mask is returned unchanged).
        mask: ``(H, W)`` bool object mask.
        px_per_m: pixels per metre at the object (focal length over distance; default
            Cornell's assumed 580 px at 0.7 m).

    Returns:
        ``(mask (H, W) bool, info)``: ``cut`` (bool), ``height_m`` (None without depth) and,
        once a raised body is found, ``flat_px`` (the pixels dropped, 0 when not cut).
    """
    import cv2

    m = np.asarray(mask, dtype=bool)
    hm = height_map_m(depth, m)
    if hm is None or height_frac <= 0:
        return m, {"cut": False, "height_m": None}
    (y0, y1, x0, x1), hc = hm
    vals = hc[np.isfinite(hc)]
    top = max(0.0, float(np.percentile(vals, 95.0)))
    info: dict[str, Any] = {"cut": False, "height_m": top}
    if top < min_object_m:
        return m, info
    below = min(flat_max_m, height_frac * top)
    mc = np.ascontiguousarray(m[y0:y1, x0:x1])
    hmed = cv2.medianBlur(np.nan_to_num(hc, nan=1e3).astype(np.float32), 5)
    k5 = np.ones((5, 5), np.uint8)
    flat = cv2.morphologyEx((mc & (hmed < below)).astype(np.uint8), cv2.MORPH_OPEN, k5) > 0
    body = cv2.morphologyEx((mc & ~flat).astype(np.uint8), cv2.MORPH_OPEN, k5) > 0
    if not body.any():
        return m, info
    # geodesic reach through the flat part: grow the body's surround within the mask one pixel
    # a step; a flat part not covered after ``reach_m`` steps reaches that far from the body
    k3 = np.ones((3, 3), np.uint8)
    keep = cv2.dilate(body.astype(np.uint8), cv2.getStructuringElement(
        cv2.MORPH_ELLIPSE, (2 * max(1, round(keep_m * px_per_m)) + 1,) * 2)) > 0
    reached, inside_u8 = keep & mc, mc.astype(np.uint8)
    for _ in range(max(1, round(reach_m * px_per_m))):
        reached = (cv2.dilate(reached.astype(np.uint8), k3) & inside_u8) > 0
    _, labels = cv2.connectedComponents((flat & ~keep).astype(np.uint8), connectivity=8)
    far_ids = np.unique(labels[flat & ~keep & ~reached])
    drop = np.isin(labels, far_ids[far_ids > 0])
    # with the part's edge pixels that the opening left neither flat nor body
    drop = (cv2.dilate(drop.astype(np.uint8), k5) > 0) & mc & ~keep
    n_drop = int(drop.sum())
    info["flat_px"] = n_drop
    if n_drop == 0 or 2 * n_drop >= int(m.sum()):
        return m, info
    out = m.copy()
    out[y0:y1, x0:x1] &= ~drop
    info["cut"] = True
    return out, info


def _swept(mask: np.ndarray, dx: float, dy: float) -> np.ndarray:
    """``mask`` (uint8) swept along the segment from 0 to ``(dx, dy)`` px: the union of its copies
    shifted by every point of it (the Minkowski sum). ``cv2.dilate`` takes the kernel's offsets
    as where to read from, so the segment is drawn to ``-(dx, dy)``."""
    import cv2

    k = int(math.ceil(max(abs(dx), abs(dy))))
    ker = np.zeros((2 * k + 1, 2 * k + 1), np.uint8)
    cv2.line(ker, (k, k), (int(round(k - dx)), int(round(k - dy))), 1, 1)
    return cv2.dilate(mask, ker)


# appendages_mask: the sweep is searched on a copy scaled so the face's radius is at most this
# (the search's cost grows with the face; the sweep is then applied at full size)
_SWEEP_SEARCH_RADIUS_PX = 24.0
# appendages_mask: an appendage is a piece of at least this many pixels (a handle is a few
# hundred; a ragged outline's blobs, a segmentation's noise, are a few pixels wide whatever
# the object's size)
_APPENDAGE_MIN_PX = 40
#: the share of a jaw plate that may lie on an appendage (:func:`clear_of_appendages`, the
#: features planner's ``appendage_obstacles``): two pixels of a 20 px plate, the pixel grid's
#: tolerance
APPENDAGE_PLATE_MAX = 0.1


def appendages_mask(whole: np.ndarray, face: np.ndarray) -> np.ndarray:
    """``(H, W)`` bool: the parts of a tall object beyond the body under its top face (a mug's
    handle), where they would be seen at the face's height.

    In perspective the body below a top face shows as the face swept along one image
    displacement (toward the point under the camera). That displacement is searched: the face
    swept (:func:`_swept`; lengths to the face's radius, 4 px and 30 degrees apart, then 1 px
    and 5 degrees about the best, on a copy scaled to a radius of at most
    ``_SWEEP_SEARCH_RADIUS_PX``) to cover the most of ``whole`` less what it spills off it.
    What of ``whole`` lies more than 2 px beyond that body, opened by a 3 px square and in
    pieces of at least ``_APPENDAGE_MIN_PX`` pixels (not a ragged outline), is an appendage;
    it is then swept back by the same displacement, to where a part lower than the face would
    stand at the face's height, since a jaw coming down beside the face meets it there. Empty
    when ``face`` explains all of ``whole``.

    Args:
        whole: ``(H, W)`` bool, the object (its flat parts already dropped).
        face: ``(H, W)`` bool, its top face (:func:`top_face_mask`).
    """
    import cv2

    m = np.asarray(whole, bool) | np.asarray(face, bool)
    out = np.zeros(m.shape, dtype=bool)
    face_px = int(np.count_nonzero(face))
    if not m.any() or face_px == 0:
        return out
    radius = math.sqrt(face_px / math.pi)  # the longest sweep tried
    ys, xs = np.nonzero(m)
    pad = 4 + int(math.ceil(radius))  # room for the sweep back
    y0, x0 = max(int(ys.min()) - pad, 0), max(int(xs.min()) - pad, 0)
    y1, x1 = int(ys.max()) + pad + 1, int(xs.max()) + pad + 1
    W = np.asarray(whole, bool)[y0:y1, x0:x1]
    F = np.asarray(face, bool)[y0:y1, x0:x1].astype(np.uint8)
    scale = min(1.0, _SWEEP_SEARCH_RADIUS_PX / radius)
    if scale < 1.0:
        size = (max(1, round(F.shape[1] * scale)), max(1, round(F.shape[0] * scale)))
        Fs = cv2.resize(F, size, interpolation=cv2.INTER_NEAREST)
        Ws = cv2.resize(W.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST).astype(bool)
    else:
        Fs, Ws = F, W

    def score(L: float, t: float) -> int:
        sw = _swept(Fs, L * math.cos(t), L * math.sin(t)).astype(bool)
        return 2 * int(np.count_nonzero(sw & Ws)) - int(np.count_nonzero(sw))

    best = (score(0.0, 0.0), 0.0, 0.0)
    for L in np.arange(4.0, radius * scale + 1e-9, 4.0):
        for a in range(0, 360, 30):
            sc = score(L, math.radians(a))
            if sc > best[0]:
                best = (sc, L, math.radians(a))
    _, L0, t0 = best
    if L0 > 0:
        for L in np.arange(max(L0 - 3.0, 1.0), L0 + 3.0 + 1e-9, 1.0):
            for da in range(-15, 16, 5):
                sc = score(L, t0 + math.radians(da))
                if sc > best[0]:
                    best = (sc, L, t0 + math.radians(da))
    dx, dy = best[1] / scale * math.cos(best[2]), best[1] / scale * math.sin(best[2])
    body = cv2.dilate(_swept(F, dx, dy), np.ones((5, 5), np.uint8)).astype(bool)
    app = cv2.morphologyEx((W & ~body).astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    _, labels, stats, _ = cv2.connectedComponentsWithStats(app, connectivity=8)
    keep = np.flatnonzero(stats[1:, cv2.CC_STAT_AREA] >= _APPENDAGE_MIN_PX) + 1
    app = np.isin(labels, keep).astype(np.uint8)
    if app.any() and (dx or dy):
        app = _swept(app, -dx, -dy)
    out[y0:y1, x0:x1] = app.astype(bool)
    return out


def clear_of_appendages(shape: MaskShape, grasp: Grasp2D, appendages: np.ndarray, jaw_px: float,
                        margin_px: float, reach_px: float, length_tol: float = 0.25,
                        on_max: float = APPENDAGE_PLATE_MAX, step_deg: float = 5.0,
                        min_length_px: float = 0.0) -> tuple[Grasp2D, dict]:
    """``grasp`` turned about its centre so that its jaws clear the object's appendages.

    When more than ``on_max`` of a jaw plate (:func:`jaw_plates_on_mask`) lands on
    ``appendages`` (:func:`appendages_mask`), the chords of ``shape`` through the grasp's centre
    every ``step_deg`` (the run of the mask: one part) that are at most ``1 + length_tol`` times
    its own, at least ``min_length_px`` and, with ``margin_px``, within ``reach_px`` are
    candidates; the chord in the middle of the widest run of directions whose plates are clear
    is taken (a mug's round rim: across the body, square to the handle), or, when that one is
    no candidate, the clear candidate farthest in angle from every blocked direction. Kept as it is when its plates are clear
    or no candidate is. Returns ``(grasp, info)``; ``info["turned_deg"]`` when turned.
    """
    app = np.asarray(appendages, bool)
    if not app.any():
        return grasp, {}
    c = np.array([grasp.x, grasp.y], dtype=np.float64)

    def chords(theta: np.ndarray):
        u = np.column_stack([np.cos(theta), np.sin(theta)])
        ext = line_extents(shape, c, u, run=True)
        a, b = c[None] + ext[:, :1] * u, c[None] + ext[:, 1:] * u
        with np.errstate(invalid="ignore"):
            on = jaw_plates_on_mask(a, b, u, app, jaw_px, margin_px)
        return a, b, ext[:, 1] - ext[:, 0], on > on_max

    _, _, own_len, own_hit = chords(np.array([grasp.angle_rad]))
    if not np.isfinite(own_len[0]) or not own_hit[0]:
        return grasp, {"appendages_px": int(app.sum())}
    theta = np.radians(np.arange(0.0, 180.0, step_deg))
    a, b, length, hit = chords(theta)

    def candidate(n: np.ndarray) -> np.ndarray:
        with np.errstate(invalid="ignore"):
            return (np.isfinite(n) & (n <= (1.0 + length_tol) * own_len[0]) & (n >= min_length_px)
                    & (n + margin_px <= reach_px))

    free = candidate(length) & ~hit
    info: dict[str, Any] = {"appendages_px": int(app.sum()), "blocked": True}
    if not free.any() or not hit.any():
        return grasp, info
    # the middle of the widest run of unblocked directions (angles mod pi), if its chord is a
    # candidate and clear; else the candidate farthest from every blocked direction
    blocked = np.sort(theta[hit])
    gaps = np.diff(np.concatenate([blocked, blocked[:1] + math.pi]))
    j = int(np.argmax(gaps))
    mid = np.array([(blocked[j] + gaps[j] / 2.0) % math.pi])
    ma, mb, m_len, m_hit = chords(mid)
    if candidate(m_len)[0] and not m_hit[0]:
        p0, p1 = ma[0], mb[0]
    else:
        gap = np.abs((theta[:, None] - blocked[None, :] + math.pi / 2) % math.pi - math.pi / 2).min(axis=1)
        k = int(np.argmax(np.where(free, gap, -1.0)))
        p0, p1 = a[k], b[k]
    turned = Grasp2D.from_contacts(p0, p1, height=grasp.height, margin_px=margin_px, score=grasp.score)
    info["turned_deg"] = float(np.degrees(angle_diff(turned.angle_rad, grasp.angle_rad)))
    return turned, info


def planning_parts(depth: np.ndarray | None, mask: np.ndarray, config, px_per_m: float = 580.0 / 0.7,
                   appendages: bool = False) -> tuple[np.ndarray, float | None, dict, np.ndarray | None]:
    """:func:`planning_mask`, and with ``appendages`` the object's appendages off its top face
    (:func:`appendages_mask` of the mask after its flat parts went, before the face was cut;
    None when no face was cut): ``(mask, height_m, info, appendages)``."""
    m = np.asarray(mask, dtype=bool)
    info: dict[str, Any] = {}
    if not m.any():
        return m, None, info, None
    if config.flat_parts:
        m, info["flat_parts"] = without_flat_parts(depth, m, px_per_m=px_per_m)
    if config.top_face:
        face, info["top_face"] = top_face_mask(depth, m, config.tall_min_m, config.top_band_frac,
                                               open_tops=config.open_tops)
        app = appendages_mask(m, face) if appendages and info["top_face"].get("cut") else None
        return face, info["top_face"].get("height_m"), info, app
    return m, object_height_m(depth, m), info, None


def planning_mask(depth: np.ndarray | None, mask: np.ndarray, config,
                  px_per_m: float = 580.0 / 0.7) -> tuple[np.ndarray, float | None, dict]:
    """The part of an object mask a top-down gripper plans on, shared by the 2D planners.

    First the flat appendages go (:func:`without_flat_parts`, when ``config.flat_parts``),
    then a tall object keeps its top face (:func:`top_face_mask`, when ``config.top_face``,
    with its ``tall_min_m``, ``top_band_frac`` and ``open_tops``).

    Args:
        depth: ``(H, W)`` float metres, or None (the mask is returned unchanged).
        mask: ``(H, W)`` bool object mask.
        config: a planner config with ``flat_parts``, ``top_face``, ``tall_min_m``,
            ``top_band_frac`` and ``open_tops``.
        px_per_m: pixels per metre at the object (the scene camera's focal length over the
            camera-to-table distance).

    Returns:
        ``(mask (H, W) bool, object height in metres or None, info)``; ``info`` holds
        ``flat_parts`` and ``top_face`` (each function's info) for the steps taken.
    """
    return planning_parts(depth, mask, config, px_per_m)[:3]


# --------------------------------------------------------------------------------------------
# bridges to segmentation and models (lazy, cached)


def scene_rgb(scene) -> np.ndarray:
    """The scene's ``(H, W, 3)`` uint8 RGB image, which the 2D planners need.

    Raises:
        UserError: the scene has no colour image (its ``r.png`` is missing); the batch records
            this as the scene's reason.
    """
    rgb = scene.rgb()
    if rgb is None:
        raise UserError(f"{scene.id}: no colour image (r.png) for this scene")
    return rgb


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


def model_conf(predictor, conf: float | None) -> float:
    """The confidence threshold a planner predicts with: ``conf`` when given, else the model's
    own validated one (``predictor.validated_conf``: where its validation F1 peaked, recorded at
    training in ``metrics.json`` and carried into the export bundle's ``model.json``), else
    :data:`toolkit.models.DEFAULT_CONF`.

    A model's scores are its own: after a few CPU epochs they sit far below 0.25 even where it is
    right (its best validation F1 at confidence 0.05), so one fixed threshold silences some
    models and floods others; the model's own validation says where its detections start to be
    worth more than they cost.
    """
    if conf is not None:
        return float(conf)
    return getattr(predictor, "validated_conf", None) or DEFAULT_CONF


def clear_predictor_cache() -> None:
    """Forget loaded models (tests that monkeypatch the loader call this)."""
    _PREDICTORS.clear()


def unit(angle_rad: float) -> np.ndarray:
    """``(2,)`` unit vector at ``angle_rad`` in pixel coordinates."""
    return np.array([math.cos(angle_rad), math.sin(angle_rad)])
