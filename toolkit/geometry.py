"""Pure 2D/3D grasp geometry shared by the reader, converters, planners and the metric.

numpy + shapely only. Every other module converts to and from these types; no other module
re-implements corners, angle wrapping or IoU.

Conventions (each is tested in tests/test_geometry.py):

* **Pixel coordinates** ``(x, y)``: x to the right, y down, origin at the top-left corner of the
  top-left pixel. Floats everywhere; integers only when writing a format that needs them.
* **Grasp2D**: a rectangle with centre ``(x, y)``; ``angle_rad`` is the direction of the gripper's
  closing motion, ``atan2(dy, dx)`` in pixel coordinates (so positive angles turn clockwise on
  screen), wrapped to ``[-pi/2, pi/2)``; ``width`` is the opening measured along that direction;
  ``height`` is the jaw size across it; ``score`` ranks candidates (higher is better).
* **Corner order** (``xyxyxyxy``, shape ``(4, 2)``): ``p0 -> p1`` runs along the closing direction
  (length ``width``), ``p1 -> p2`` along the jaw (length ``height``)::

      p0 = c - w/2 u - h/2 v     p1 = c + w/2 u - h/2 v
      p3 = c - w/2 u + h/2 v     p2 = c + w/2 u + h/2 v      u = (cos a, sin a), v = (-sin a, cos a)

  This is the Cornell ``cpos``/``cneg`` order (first edge = closing direction).
* **Angle wrap**: ``wrap_angle(a) = ((a + pi/2) mod pi) - pi/2`` maps onto ``[-pi/2, pi/2)``;
  a rectangle and its 180-degree rotation are the same grasp.
* **Angle difference** modulo pi: ``d = |((a - b + pi/2) mod pi) - pi/2|`` in ``[0, pi/2]``.
* **OrientedBox**: a detection box (edge/corner feature, grasp, object) with centre, ``w`` along
  ``angle_rad`` and ``h`` across it, same corner order as Grasp2D. No long-side rule is imposed
  here; label formats that impose one (Ultralytics) live in ``toolkit.labels``.
* **OBB label lines** (Ultralytics/YOLO-OBB): ``class x1 y1 x2 y2 x3 y3 x4 y4`` with coordinates
  normalised by image width (x) and height (y) to ``[0, 1]``.
* **IoU**: ``iou_exact`` is polygon geometry (shapely); ``iou_raster`` reproduces the reference
  implementation of GG-CNN/GR-ConvNet: corners rounded to integers, polygons filled on the pixel
  grid where a pixel ``(col, row)`` is in a polygon when its integer centre lies inside *or on the
  boundary* (scikit-image ``draw.polygon``), pixels with negative coordinates dropped, IoU = count
  ratio. Rasterisation assumes convex quadrilaterals (every rectangle is; a rounded one is treated
  as the convex hull of its rows' spans).
* **3D**: metres, right-handed camera frame (x right, y down, z forward); a 3D grasp is a 4x4 pose
  plus opening width, and projects to a Grasp2D with a pinhole camera.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
import shapely

HALF_PI = math.pi / 2.0

__all__ = [
    "Grasp2D",
    "GraspArray",
    "OrientedBox",
    "Grasp3D",
    "wrap_angle",
    "angle_diff",
    "line_intersection",
    "rect_to_corners",
    "corners_to_rect",
    "normalised_to_pixels",
    "pixels_to_normalised",
    "format_obb_line",
    "parse_obb_line",
    "iou_exact",
    "iou_exact_matrix",
    "iou_raster",
    "raster_fill_count",
    "project_points",
]


# --------------------------------------------------------------------------------------------
# angles


def wrap_angle(angle_rad):
    """Wrap angles onto ``[-pi/2, pi/2)`` (a grasp is symmetric under a half turn).

    Args:
        angle_rad: scalar or array of angles in radians.

    Returns:
        Same shape as the input; a float for scalar input.
    """
    wrapped = np.mod(np.asarray(angle_rad, dtype=np.float64) + HALF_PI, math.pi) - HALF_PI
    # mod can return exactly pi for tiny negative inputs through rounding; fold it back.
    wrapped = np.where(wrapped >= HALF_PI, wrapped - math.pi, wrapped)
    return float(wrapped) if np.ndim(wrapped) == 0 else wrapped


def angle_diff(a_rad, b_rad):
    """Unsigned angle difference modulo pi, ``|((a - b + pi/2) mod pi) - pi/2|``, in ``[0, pi/2]``.

    Args:
        a_rad, b_rad: broadcastable scalars or arrays of angles in radians.
    """
    d = np.abs(np.mod(np.asarray(a_rad, dtype=np.float64) - b_rad + HALF_PI, math.pi) - HALF_PI)
    return float(d) if np.ndim(d) == 0 else d


def line_intersection(p: np.ndarray, u: np.ndarray, q: np.ndarray, v: np.ndarray) -> np.ndarray | None:
    """Intersection ``(2,)`` of the image lines ``p + s u`` and ``q + t v`` (all ``(2,)``; unit
    directions make the parallel test an angle test); None when nearly parallel."""
    den = u[0] * v[1] - u[1] * v[0]
    if abs(den) < 1e-6:
        return None
    s = ((q[0] - p[0]) * v[1] - (q[1] - p[1]) * v[0]) / den
    return p + s * u


# --------------------------------------------------------------------------------------------
# rectangles <-> corners


def rect_to_corners(x, y, angle_rad, width, height) -> np.ndarray:
    """Corners of rectangles in the module's corner order.

    Args:
        x, y, angle_rad, width, height: broadcastable scalars or arrays of shape ``(N,)``.

    Returns:
        ``(4, 2)`` for scalar inputs, else ``(N, 4, 2)`` float64.
    """
    x, y, a, w, h = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64) for v in (x, y, angle_rad, width, height)))
    scalar = x.ndim == 0
    x, y, a, w, h = (np.atleast_1d(v) for v in (x, y, a, w, h))
    ux, uy = np.cos(a), np.sin(a)
    vx, vy = -uy, ux
    hw, hh = w / 2.0, h / 2.0
    sx = np.array([-1.0, 1.0, 1.0, -1.0])  # along u
    sy = np.array([-1.0, -1.0, 1.0, 1.0])  # along v
    cx = x[:, None] + sx[None] * hw[:, None] * ux[:, None] + sy[None] * hh[:, None] * vx[:, None]
    cy = y[:, None] + sx[None] * hw[:, None] * uy[:, None] + sy[None] * hh[:, None] * vy[:, None]
    out = np.stack([cx, cy], axis=-1)
    return out[0] if scalar else out


def corners_to_rect(corners) -> np.ndarray:
    """Rectangle parameters from corners whose first edge runs along the closing direction.

    Tolerates slightly non-rectangular quadrilaterals (hand-labelled Cornell rectangles): the
    centre is the corner mean, ``width`` the mean length of edges p0p1 and p3p2, ``height`` the
    mean of p1p2 and p0p3, and the angle that of the summed vectors p0->p1 + p3->p2.

    Args:
        corners: ``(4, 2)`` or ``(N, 4, 2)``.

    Returns:
        ``(5,)`` or ``(N, 5)`` float64 columns ``x, y, angle_rad, width, height``.
    """
    c = np.asarray(corners, dtype=np.float64)
    single = c.ndim == 2
    if single:
        c = c[None]
    if c.ndim != 3 or c.shape[1:] != (4, 2):
        raise ValueError(f"corners must have shape (4, 2) or (N, 4, 2), got {np.shape(corners)}")
    centre = c.mean(axis=1)
    along = (c[:, 1] - c[:, 0]) + (c[:, 2] - c[:, 3])
    width = 0.5 * (np.linalg.norm(c[:, 1] - c[:, 0], axis=1) + np.linalg.norm(c[:, 2] - c[:, 3], axis=1))
    height = 0.5 * (np.linalg.norm(c[:, 2] - c[:, 1], axis=1) + np.linalg.norm(c[:, 3] - c[:, 0], axis=1))
    angle = wrap_angle(np.arctan2(along[:, 1], along[:, 0]))
    out = np.column_stack([centre[:, 0], centre[:, 1], np.atleast_1d(angle), width, height])
    return out[0] if single else out


# --------------------------------------------------------------------------------------------
# types


def _check_finite(name: str, **values: float) -> None:
    for key, value in values.items():
        if not math.isfinite(value):
            raise ValueError(f"{name}.{key} must be finite, got {value!r}")


@dataclass(frozen=True)
class Grasp2D:
    """A planar parallel-jaw grasp rectangle in pixel coordinates (see module conventions).

    ``angle_rad`` is wrapped to ``[-pi/2, pi/2)`` on construction; ``width`` (opening, px) and
    ``height`` (jaw size, px) must be non-negative.
    """

    x: float
    y: float
    angle_rad: float
    width: float
    height: float
    score: float = 0.0

    def __post_init__(self) -> None:
        values = {k: float(getattr(self, k)) for k in ("x", "y", "angle_rad", "width", "height", "score")}
        _check_finite("Grasp2D", **values)
        if values["width"] < 0 or values["height"] < 0:
            raise ValueError(f"Grasp2D width/height must be >= 0, got {values['width']}, {values['height']}")
        values["angle_rad"] = wrap_angle(values["angle_rad"])
        for k, v in values.items():
            object.__setattr__(self, k, v)

    @property
    def center(self) -> tuple[float, float]:
        return (self.x, self.y)

    def corners(self) -> np.ndarray:
        """``(4, 2)`` corners, p0->p1 along the closing direction."""
        return rect_to_corners(self.x, self.y, self.angle_rad, self.width, self.height)

    def contacts(self) -> np.ndarray:
        """``(2, 2)`` jaw contact points: centre -/+ width/2 along the closing direction."""
        u = np.array([math.cos(self.angle_rad), math.sin(self.angle_rad)])
        c = np.array([self.x, self.y])
        return np.stack([c - u * self.width / 2.0, c + u * self.width / 2.0])

    @classmethod
    def from_corners(cls, corners, score: float = 0.0) -> Grasp2D:
        """From ``(4, 2)`` corners in Cornell order (first edge = closing direction)."""
        x, y, a, w, h = corners_to_rect(corners)
        return cls(x, y, a, w, h, score)

    @classmethod
    def from_contacts(cls, p0, p1, height: float, margin_px: float = 0.0, score: float = 0.0) -> Grasp2D:
        """From two jaw contact points: opening = their distance + ``margin_px``."""
        p0, p1 = np.asarray(p0, dtype=float), np.asarray(p1, dtype=float)
        d = p1 - p0
        return cls((p0[0] + p1[0]) / 2, (p0[1] + p1[1]) / 2, math.atan2(d[1], d[0]),
                   float(np.hypot(*d)) + margin_px, height, score)

    def to_dict(self) -> dict[str, float]:
        """The predictions-file form ``{"x", "y", "angle_rad", "width", "height", "score"}``."""
        return {"x": self.x, "y": self.y, "angle_rad": self.angle_rad, "width": self.width,
                "height": self.height, "score": self.score}

    @classmethod
    def from_dict(cls, d: dict) -> Grasp2D:
        """Inverse of :meth:`to_dict`; missing ``score`` is 0. Raises KeyError/ValueError."""
        return cls(float(d["x"]), float(d["y"]), float(d["angle_rad"]), float(d["width"]),
                   float(d["height"]), float(d.get("score", 0.0)))


@dataclass(frozen=True)
class OrientedBox:
    """An oriented detection box in pixels: centre, ``w`` along ``angle_rad``, ``h`` across it.

    ``angle_rad`` is wrapped to ``[-pi/2, pi/2)``. ``class_id``/``class_name`` name the class,
    ``score`` the confidence.
    """

    cx: float
    cy: float
    w: float
    h: float
    angle_rad: float
    class_id: int = 0
    score: float = 1.0
    class_name: str = ""

    def __post_init__(self) -> None:
        values = {k: float(getattr(self, k)) for k in ("cx", "cy", "w", "h", "angle_rad", "score")}
        _check_finite("OrientedBox", **values)
        if values["w"] < 0 or values["h"] < 0:
            raise ValueError(f"OrientedBox w/h must be >= 0, got {values['w']}, {values['h']}")
        values["angle_rad"] = wrap_angle(values["angle_rad"])
        for k, v in values.items():
            object.__setattr__(self, k, v)
        object.__setattr__(self, "class_id", int(self.class_id))

    def corners(self) -> np.ndarray:
        """``(4, 2)`` corners, p0->p1 along ``angle_rad`` (length ``w``)."""
        return rect_to_corners(self.cx, self.cy, self.angle_rad, self.w, self.h)

    @classmethod
    def from_corners(cls, corners, class_id: int = 0, score: float = 1.0, class_name: str = "") -> OrientedBox:
        x, y, a, w, h = corners_to_rect(corners)
        return cls(x, y, w, h, a, class_id, score, class_name)

    def to_dict(self) -> dict:
        return {"cx": self.cx, "cy": self.cy, "w": self.w, "h": self.h, "angle_rad": self.angle_rad,
                "class_id": self.class_id, "class_name": self.class_name, "score": self.score,
                "corners": self.corners().tolist()}


@dataclass(frozen=True)
class GraspArray:
    """A batch of N grasps as one ``(N, 6)`` float64 array, columns
    ``x, y, angle_rad, width, height, score`` (angles wrapped). Read-only."""

    data: np.ndarray = field(repr=False)

    COLUMNS = ("x", "y", "angle_rad", "width", "height", "score")

    def __post_init__(self) -> None:
        arr = np.array(self.data, dtype=np.float64, copy=True).reshape(-1, 6) if np.size(self.data) else np.zeros((0, 6))
        if not np.all(np.isfinite(arr)):
            raise ValueError("GraspArray values must be finite")
        arr[:, 2] = wrap_angle(arr[:, 2]) if len(arr) else arr[:, 2]
        arr.setflags(write=False)
        object.__setattr__(self, "data", arr)

    def __len__(self) -> int:
        return len(self.data)

    def __getitem__(self, i: int) -> Grasp2D:
        return Grasp2D(*self.data[i])

    def __iter__(self):
        return (Grasp2D(*row) for row in self.data)

    @classmethod
    def from_grasps(cls, grasps: Iterable[Grasp2D]) -> GraspArray:
        rows = [[g.x, g.y, g.angle_rad, g.width, g.height, g.score] for g in grasps]
        return cls(np.asarray(rows, dtype=np.float64).reshape(-1, 6))

    @classmethod
    def from_corners(cls, corners, scores=None) -> GraspArray:
        """From ``(N, 4, 2)`` Cornell-order corners; ``scores`` ``(N,)`` defaults to 0."""
        c = np.asarray(corners, dtype=np.float64).reshape(-1, 4, 2)
        rect = corners_to_rect(c) if len(c) else np.zeros((0, 5))
        s = np.zeros(len(c)) if scores is None else np.asarray(scores, dtype=np.float64)
        return cls(np.column_stack([rect, s]))

    @property
    def angle_rad(self) -> np.ndarray:
        return self.data[:, 2]

    def corners(self) -> np.ndarray:
        """``(N, 4, 2)`` corners."""
        if not len(self):
            return np.zeros((0, 4, 2))
        d = self.data
        return rect_to_corners(d[:, 0], d[:, 1], d[:, 2], d[:, 3], d[:, 4]).reshape(-1, 4, 2)


@dataclass(frozen=True)
class Grasp3D:
    """A 3D parallel-jaw grasp: ``pose`` (4x4, camera frame, metres; its x axis is the closing
    direction, z the approach direction), ``width`` opening in metres, ``score`` and a free-form
    ``kind`` (``top``, ``side``, ``pinch``, ...)."""

    pose: np.ndarray = field(repr=False)
    width: float
    score: float = 0.0
    kind: str = ""

    def __post_init__(self) -> None:
        pose = np.array(self.pose, dtype=np.float64, copy=True)
        if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
            raise ValueError(f"Grasp3D.pose must be a finite 4x4 matrix, got shape {pose.shape}")
        pose.setflags(write=False)
        object.__setattr__(self, "pose", pose)
        _check_finite("Grasp3D", width=float(self.width), score=float(self.score))

    def to_grasp2d(self, K, jaw_size_m: float = 0.02) -> Grasp2D:
        """Project to a Grasp2D with pinhole intrinsics ``K`` (3x3): the two jaw tips
        ``t -/+ width/2 * x_axis`` project to the contacts; jaw size is ``jaw_size_m`` at the
        grasp's depth."""
        t = self.pose[:3, 3]
        ax = self.pose[:3, 0]
        tips = np.stack([t - ax * self.width / 2, t + ax * self.width / 2])
        uv = project_points(tips, K)
        fx = float(np.asarray(K)[0, 0])
        h_px = jaw_size_m * fx / max(float(t[2]), 1e-6)
        return Grasp2D.from_contacts(uv[0], uv[1], height=h_px, score=self.score)


def project_points(points_xyz, K) -> np.ndarray:
    """Pinhole projection of ``(N, 3)`` camera-frame points (z > 0) to ``(N, 2)`` pixels."""
    p = np.asarray(points_xyz, dtype=np.float64).reshape(-1, 3)
    K = np.asarray(K, dtype=np.float64)
    z = np.where(np.abs(p[:, 2]) < 1e-12, 1e-12, p[:, 2])
    u = K[0, 0] * p[:, 0] / z + K[0, 2]
    v = K[1, 1] * p[:, 1] / z + K[1, 2]
    return np.column_stack([u, v])


# --------------------------------------------------------------------------------------------
# YOLO-OBB label lines


def pixels_to_normalised(corners_px, img_w: int, img_h: int) -> np.ndarray:
    """``(..., 2)`` pixel coordinates -> coordinates divided by image width (x) and height (y)."""
    return np.asarray(corners_px, dtype=np.float64) / np.array([img_w, img_h], dtype=np.float64)


def normalised_to_pixels(corners_norm, img_w: int, img_h: int) -> np.ndarray:
    """Inverse of :func:`pixels_to_normalised`."""
    return np.asarray(corners_norm, dtype=np.float64) * np.array([img_w, img_h], dtype=np.float64)


def format_obb_line(class_id: int, corners_px, img_w: int, img_h: int, clip: bool = True, digits: int = 6) -> str:
    """One YOLO-OBB label line ``class x1 y1 ... x4 y4`` from ``(4, 2)`` pixel corners.

    With ``clip`` the normalised coordinates are clipped to ``[0, 1]`` (Ultralytics drops labels
    outside the image otherwise).
    """
    n = pixels_to_normalised(np.asarray(corners_px).reshape(4, 2), img_w, img_h)
    if clip:
        n = np.clip(n, 0.0, 1.0)
    return " ".join([str(int(class_id))] + [f"{v:.{digits}f}" for v in n.reshape(-1)])


def parse_obb_line(line: str, img_w: int, img_h: int) -> tuple[int, np.ndarray]:
    """Parse ``class x1 y1 ... x4 y4`` (normalised) into ``(class_id, (4, 2) pixel corners)``.

    Raises:
        ValueError: wrong field count, non-numeric or non-finite values.
    """
    parts = line.split()
    if len(parts) != 9:
        raise ValueError(f"OBB label line needs 9 fields (class + 8 coordinates), got {len(parts)}")
    try:
        cls_f = float(parts[0])
        vals = np.array([float(p) for p in parts[1:]], dtype=np.float64)
    except ValueError as exc:
        raise ValueError(f"OBB label line has a non-number: {exc}") from None
    if not (np.all(np.isfinite(vals)) and math.isfinite(cls_f)) or cls_f != int(cls_f) or cls_f < 0:
        raise ValueError("OBB label line has a non-finite value or a bad class id")
    return int(cls_f), normalised_to_pixels(vals.reshape(4, 2), img_w, img_h)


# --------------------------------------------------------------------------------------------
# IoU


def _as_quads(c) -> np.ndarray:
    arr = np.asarray(c, dtype=np.float64)
    if arr.ndim == 2:
        arr = arr[None]
    if arr.ndim != 3 or arr.shape[1:] != (4, 2):
        raise ValueError(f"expected (4, 2) or (N, 4, 2) corners, got {np.shape(c)}")
    return arr


def _signed_area(poly: np.ndarray) -> np.ndarray:
    """Shoelace signed area of ``(N, K, 2)`` closed-implicitly polygons -> ``(N,)``."""
    x, y = poly[..., 0], poly[..., 1]
    return 0.5 * np.sum(x * np.roll(y, -1, axis=-1) - np.roll(x, -1, axis=-1) * y, axis=-1)


def _is_convex(quads: np.ndarray) -> np.ndarray:
    """``(N,)`` True where the quad's turns all have one sign (convex, consistently ordered)."""
    e = np.roll(quads, -1, axis=1) - quads
    cross = e[:, :, 0] * np.roll(e, -1, axis=1)[:, :, 1] - e[:, :, 1] * np.roll(e, -1, axis=1)[:, :, 0]
    return np.all(cross >= -1e-12, axis=1) | np.all(cross <= 1e-12, axis=1)


def _convex_intersection_area(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Intersection area of paired convex quads by vectorised Sutherland-Hodgman clipping.

    Args:
        a, b: ``(N, 4, 2)`` convex quads (either orientation).

    Returns:
        ``(N,)`` areas, exact up to float rounding.
    """
    n = len(a)
    kmax = 8  # a convex quad clipped by a convex quad has at most 8 vertices
    poly = np.zeros((n, kmax, 2))
    poly[:, :4] = a
    poly[:, 4:] = a[:, 3:4]
    count = np.full(n, 4)
    orient = np.sign(_signed_area(b))
    idx = np.arange(kmax)
    for k in range(4):
        e0, e1 = b[:, k], b[:, (k + 1) % 4]
        d = e1 - e0

        def side(p, e0=e0, d=d):
            return orient[:, None] * (d[:, None, 0] * (p[..., 1] - e0[:, None, 1]) - d[:, None, 1] * (p[..., 0] - e0[:, None, 0]))

        cur = poly
        prev_idx = np.where(idx[None] == 0, count[:, None] - 1, idx[None] - 1)
        prev = np.take_along_axis(poly, prev_idx[..., None], axis=1)
        s_cur, s_prev = side(cur), side(prev)
        live = idx[None] < count[:, None]
        in_cur, in_prev = s_cur >= 0, s_prev >= 0
        denom = s_prev - s_cur
        t = np.where(np.abs(denom) > 0, s_prev / np.where(np.abs(denom) > 0, denom, 1.0), 0.0)
        inter = prev + t[..., None] * (cur - prev)
        emit_inter = live & (in_cur != in_prev)
        emit_cur = live & in_cur
        cand = np.stack([inter, cur], axis=2).reshape(n, 2 * kmax, 2)
        mask = np.stack([emit_inter, emit_cur], axis=2).reshape(n, 2 * kmax)
        order = np.argsort(~mask, axis=1, kind="stable")[:, :kmax]
        poly = np.take_along_axis(cand, order[..., None], axis=1)
        count = np.minimum(mask.sum(axis=1), kmax)
        last = np.take_along_axis(poly, np.maximum(count - 1, 0)[:, None, None].repeat(2, axis=2), axis=1)
        poly = np.where((idx[None] < count[:, None])[..., None], poly, last)
    area = np.abs(_signed_area(poly))
    return np.where(count >= 3, area, 0.0)


def _shapely_intersection_area(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Intersection area of paired quads of any shape with shapely (convex hull of invalid ones)."""

    def polys(q):
        p = shapely.polygons(np.concatenate([q, q[:, :1]], axis=1))
        bad = ~shapely.is_valid(p)
        if np.any(bad):
            p = p.copy()
            p[bad] = shapely.convex_hull(p[bad])
        return p

    return shapely.area(shapely.intersection(polys(a), polys(b)))


def iou_exact(a_corners, b_corners) -> np.ndarray:
    """Exact polygon IoU of paired quadrilaterals (element-wise, broadcast ``(1,4,2)`` vs ``(N,4,2)``).

    Convex quads (every rectangle) are clipped against each other in vectorised numpy; any other
    pair goes through shapely 2's array functions (a self-intersecting quad, i.e. corners given
    in a crossed order, is replaced by its convex hull so IoU does not depend on vertex order).

    Args:
        a_corners, b_corners: ``(4, 2)`` or ``(N, 4, 2)`` corner arrays in pixels.

    Returns:
        ``(N,)`` float64 IoU in ``[0, 1]`` (0 where both areas are 0).
    """
    a, b = _as_quads(a_corners), _as_quads(b_corners)
    a, b = (np.ascontiguousarray(v) for v in np.broadcast_arrays(a, b))
    convex = _is_convex(a) & _is_convex(b)
    inter = np.zeros(len(a))
    if np.any(convex):
        inter[convex] = _convex_intersection_area(a[convex], b[convex])
    area_a, area_b = np.abs(_signed_area(a)), np.abs(_signed_area(b))
    if not np.all(convex):
        other = ~convex
        inter[other] = _shapely_intersection_area(a[other], b[other])
        area_a[other] = shapely.area(shapely.convex_hull(shapely.multipoints(a[other])))
        area_b[other] = shapely.area(shapely.convex_hull(shapely.multipoints(b[other])))
    union = area_a + area_b - inter
    iou = np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)
    return np.clip(iou, 0.0, 1.0)


def iou_exact_matrix(a_corners, b_corners) -> np.ndarray:
    """All-pairs exact IoU: ``(N, 4, 2)`` x ``(M, 4, 2)`` -> ``(N, M)``."""
    a, b = _as_quads(a_corners), _as_quads(b_corners)
    n, m = len(a), len(b)
    if n == 0 or m == 0:
        return np.zeros((n, m))
    ia = np.repeat(np.arange(n), m)
    ib = np.tile(np.arange(m), n)
    return iou_exact(a[ia], b[ib]).reshape(n, m)


_EPS = 1e-9


def _row_spans(quads_int: np.ndarray, rows: np.ndarray):
    """Closed integer column spans of convex integer quads on integer rows.

    Args:
        quads_int: ``(P, 4, 2)`` float64 integer-valued corners (x, y).
        rows: ``(P, R)`` row (y) values.

    Returns:
        ``lo, hi`` each ``(P, R)``: first and last filled column (``hi < lo`` means empty); pixels
        with negative coordinates are excluded, as scikit-image's ``draw.polygon`` drops them.
    """
    x0, y0 = quads_int[:, :, 0], quads_int[:, :, 1]
    x1, y1 = np.roll(x0, -1, axis=1), np.roll(y0, -1, axis=1)
    ymin_e, ymax_e = np.minimum(y0, y1), np.maximum(y0, y1)
    r = rows[:, :, None]  # (P, R, 1)
    hit = (r >= ymin_e[:, None, :]) & (r <= ymax_e[:, None, :])  # (P, R, 4)
    dy = (y1 - y0)[:, None, :]
    horizontal = dy == 0
    t = np.where(horizontal, 0.0, (r - y0[:, None, :]) / np.where(horizontal, 1.0, dy))
    xa = x0[:, None, :] + t * (x1 - x0)[:, None, :]
    # a horizontal edge on the row covers its whole extent
    xlo_e = np.where(horizontal, np.minimum(x0, x1)[:, None, :], xa)
    xhi_e = np.where(horizontal, np.maximum(x0, x1)[:, None, :], xa)
    lo = np.min(np.where(hit, xlo_e, np.inf), axis=2)
    hi = np.max(np.where(hit, xhi_e, -np.inf), axis=2)
    lo = np.maximum(np.ceil(lo - _EPS), 0.0)
    hi = np.floor(hi + _EPS)
    valid = (rows >= 0) & np.isfinite(lo) & np.isfinite(hi)
    lo = np.where(valid, lo, 1.0)
    hi = np.where(valid, hi, 0.0)
    return lo, hi


def raster_fill_count(corners) -> np.ndarray:
    """Number of pixels the reference rasteriser fills for each quad (corners rounded first).

    Args:
        corners: ``(4, 2)`` or ``(N, 4, 2)``.

    Returns:
        ``(N,)`` int64 pixel counts.
    """
    q = np.round(_as_quads(corners))
    ymin = q[:, :, 1].min(axis=1)
    ymax = q[:, :, 1].max(axis=1)
    nrows = int((ymax - ymin).max()) + 1 if len(q) else 0
    rows = ymin[:, None] + np.arange(nrows)[None]
    rows = np.where(rows <= ymax[:, None], rows, -1)
    lo, hi = _row_spans(q, rows)
    return np.maximum(hi - lo + 1, 0).sum(axis=1).astype(np.int64)


def iou_raster(a_corners, b_corners, chunk: int = 8192) -> np.ndarray:
    """Reference-compatible raster IoU of paired quads (element-wise, broadcastable like
    :func:`iou_exact`). Corners are rounded to integers with round-half-even, as Python's ``round``
    in the reference parser does. Degenerate quads (zero area after rounding) may differ from
    scikit-image by a few pixels; their IoU is ~0 either way.

    Args:
        a_corners, b_corners: ``(4, 2)`` or ``(N, 4, 2)``.
        chunk: pairs per vectorised block (bounds memory).

    Returns:
        ``(N,)`` float64.
    """
    a, b = _as_quads(a_corners), _as_quads(b_corners)
    a, b = np.broadcast_arrays(a, b)
    a, b = np.round(a), np.round(b)
    out = np.zeros(len(a))
    for s in range(0, len(a), chunk):
        qa, qb = a[s:s + chunk], b[s:s + chunk]
        ymin = np.minimum(qa[:, :, 1].min(1), qb[:, :, 1].min(1))
        ymax = np.maximum(qa[:, :, 1].max(1), qb[:, :, 1].max(1))
        nrows = int((ymax - ymin).max()) + 1
        rows = ymin[:, None] + np.arange(nrows)[None]
        rows = np.where(rows <= ymax[:, None], rows, -1)
        lo_a, hi_a = _row_spans(qa, rows)
        lo_b, hi_b = _row_spans(qb, rows)
        area_a = np.maximum(hi_a - lo_a + 1, 0).sum(1)
        area_b = np.maximum(hi_b - lo_b + 1, 0).sum(1)
        inter = np.maximum(np.minimum(hi_a, hi_b) - np.maximum(lo_a, lo_b) + 1, 0)
        inter = np.where((hi_a >= lo_a) & (hi_b >= lo_b), inter, 0).sum(1)
        union = area_a + area_b - inter
        out[s:s + chunk] = np.where(union > 0, inter / np.maximum(union, 1), 0.0)
    return out


def grasps_corners(grasps: Sequence[Grasp2D]) -> np.ndarray:
    """``(N, 4, 2)`` corners of a sequence of grasps."""
    return GraspArray.from_grasps(grasps).corners()
