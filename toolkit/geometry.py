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
  implementation of GG-CNN/GR-ConvNet pixel for pixel: the predicted quad keeps its float
  corners, the ground truth is rounded half to even, both are filled on the pixel grid with
  scikit-image's ``draw.polygon`` rule (a pixel ``(col, row)`` is in when its integer centre is
  inside, on an edge or on a vertex, decided by the same float crossing test), pixels with
  negative coordinates dropped, IoU = count ratio (0 when either polygon is empty).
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


def boxes_corners(boxes) -> np.ndarray:
    """``(N, 4, 2)`` corners of a sequence of :class:`OrientedBox` (``N`` may be 0), in one
    vectorised :func:`rect_to_corners`."""
    if not len(boxes):
        return np.zeros((0, 4, 2))
    params = np.array([[b.cx, b.cy, b.angle_rad, b.w, b.h] for b in boxes], dtype=np.float64)
    return rect_to_corners(*params.T)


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


#: scikit-image's vertex tolerance in ``point_in_polygon``.
_VERTEX_EPS = 1e-12
#: An edge crossing this close to an integer column is decided by scikit-image's own formula.
_NEAR_COLUMN = 1e-6


def _scan_range(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """scikit-image ``draw.polygon``'s scan box ``(minr, maxr, minc, maxc)``, each ``(P,)``:
    ``int(max(0, min))`` and ``ceil(max)`` of the rows (y) and columns (x)."""
    x, y = q[:, :, 0], q[:, :, 1]
    return (np.floor(np.maximum(y.min(1), 0.0)), np.ceil(y.max(1)),
            np.floor(np.maximum(x.min(1), 0.0)), np.ceil(x.max(1)))


def _point_in_polygon(xp: np.ndarray, yp: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """scikit-image's ``point_in_polygon`` (O'Rourke's crossing test), vectorised with the same
    float64 operations: True for inside, on an edge, or within 1e-12 of a vertex.

    Args:
        xp, yp: ``(..., V)`` polygon columns / rows.
        x, y: ``(...)`` point columns / rows (broadcast against ``xp[..., 0]``).
    """
    x, y = np.asarray(x, np.float64)[..., None], np.asarray(y, np.float64)[..., None]
    x0, y0 = xp - x, yp - y  # vertex i
    x1, y1 = np.roll(x0, 1, axis=-1), np.roll(y0, 1, axis=-1)  # vertex i - 1
    vertex = ((np.abs(x0) < _VERTEX_EPS) & (np.abs(y0) < _VERTEX_EPS)).any(-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        cross = (x0 * y1 - x1 * y0) / (y1 - y0)
    right = (((y0 > 0) != (y1 > 0)) & (cross > 0)).sum(-1)
    left = (((y0 < 0) != (y1 < 0)) & (cross < 0)).sum(-1)
    return vertex | (right % 2 == 1) | (left % 2 == 1)


def _weakly_convex(q: np.ndarray) -> np.ndarray:
    """``(P,)`` True where a quad has a positive area and its turns never change sign (exact
    test; a zero-area quad fills only scattered vertex and edge pixels)."""
    e = np.roll(q, -1, axis=1) - q
    f = np.roll(e, -1, axis=1)
    cross = e[:, :, 0] * f[:, :, 1] - e[:, :, 1] * f[:, :, 0]
    return (np.all(cross >= 0, axis=1) | np.all(cross <= 0, axis=1)) & (_signed_area(q) != 0)


def _convex_spans(q: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Column spans scikit-image's ``draw.polygon`` fills on given rows of convex quads.

    Inside a convex quad the filled pixels of a row are those of the closed chord between its
    boundary crossings (scikit-image counts edge and vertex pixels in); a chord end within 1e-6
    of an integer column is decided by :func:`_point_in_polygon` there, so float rounding falls
    exactly as in scikit-image.

    Args:
        q: ``(P, 4, 2)`` convex quads (``x`` = column, ``y`` = row).
        rows: ``(P, R)`` integer-valued rows; rows outside a quad's scan box are empty.

    Returns:
        ``lo, hi`` each ``(P, R)``: first and last filled column (``hi < lo``: empty row).
    """
    minr, maxr, minc, maxc = _scan_range(q)
    xa, ya = q[:, None, :, 0], q[:, None, :, 1]
    xb, yb = np.roll(xa, -1, axis=2), np.roll(ya, -1, axis=2)
    r = rows[:, :, None]
    hit = (r >= np.minimum(ya, yb)) & (r <= np.maximum(ya, yb))
    flat = ya == yb
    with np.errstate(divide="ignore", invalid="ignore"):
        xr = xa + (r - ya) * ((xb - xa) / np.where(flat, 1.0, yb - ya))
    x_lo = np.min(np.where(hit, np.where(flat, np.minimum(xa, xb), xr), np.inf), axis=2)
    x_hi = np.max(np.where(hit, np.where(flat, np.maximum(xa, xb), xr), -np.inf), axis=2)
    lo, hi = np.ceil(x_lo), np.floor(x_hi)
    for end, sign in ((x_lo, 1), (x_hi, -1)):
        c0 = np.rint(end)
        with np.errstate(invalid="ignore"):  # empty rows: +-inf
            pi, ri = np.nonzero(np.isfinite(end) & (np.abs(end - c0) < _NEAR_COLUMN))
        if len(pi):
            cols = c0[pi, ri]
            filled = _point_in_polygon(q[pi, :, 0], q[pi, :, 1], cols, rows[pi, ri])
            (lo if sign == 1 else hi)[pi, ri] = np.where(filled, cols, cols + sign)
    lo = np.maximum(lo, minc[:, None])
    hi = np.minimum(hi, maxc[:, None])
    valid = (rows >= minr[:, None]) & (rows <= maxr[:, None]) & np.isfinite(lo) & np.isfinite(hi)
    return np.where(valid, lo, 1.0), np.where(valid, hi, 0.0)


def _polygon_pixels(q: np.ndarray) -> set[tuple[int, int]]:
    """The ``(row, col)`` pixels scikit-image's ``draw.polygon`` fills for one ``(4, 2)`` quad
    (any shape), by testing every pixel centre of its scan box."""
    minr, maxr, minc, maxc = (int(v[0]) for v in _scan_range(q[None]))
    if maxr < minr or maxc < minc:
        return set()
    rr, cc = np.mgrid[minr:maxr + 1, minc:maxc + 1]
    inside = _point_in_polygon(q[None, None, :, 0], q[None, None, :, 1], cc, rr)
    return set(zip(rr[inside].tolist(), cc[inside].tolist()))


def _pair_rows(qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
    """``(P, R)`` rows covering both scan boxes of each pair (padded with -1, an empty row)."""
    ra0, ra1, _, _ = _scan_range(qa)
    rb0, rb1, _, _ = _scan_range(qb)
    r0, r1 = np.minimum(ra0, rb0), np.maximum(ra1, rb1)
    n = int(max((r1 - r0).max(), -1)) + 1 if len(qa) else 0
    rows = r0[:, None] + np.arange(max(n, 0))[None]
    return np.where(rows <= r1[:, None], rows, -1.0)


def raster_fill_count(corners, round_corners: bool = True) -> np.ndarray:
    """Number of pixels scikit-image's ``draw.polygon`` fills for each quad.

    Args:
        corners: ``(4, 2)`` or ``(N, 4, 2)``.
        round_corners: round corners half to even first (the reference's ground truth).

    Returns:
        ``(N,)`` int64 pixel counts.
    """
    q = _as_quads(corners)
    q = np.rint(q) if round_corners else q
    out = np.zeros(len(q), dtype=np.int64)
    convex = _weakly_convex(q) if len(q) else np.zeros(0, bool)
    if convex.any():
        qc = q[convex]
        lo, hi = _convex_spans(qc, _pair_rows(qc, qc))
        out[convex] = np.maximum(hi - lo + 1, 0).sum(1)
    for i in np.flatnonzero(~convex):
        out[i] = len(_polygon_pixels(q[i]))
    return out


def iou_raster(pred_corners, gt_corners, chunk: int = 4096) -> np.ndarray:
    """The reference implementation's raster IoU of paired quads (element-wise, broadcastable
    like :func:`iou_exact`): the **predicted** quad keeps its float corners, the **ground truth**
    is rounded half to even (Python's ``round`` in the reference parser); each is filled with
    scikit-image's ``draw.polygon`` rule (a pixel whose integer centre is inside, on an edge or
    on a vertex; pixels with negative coordinates dropped), pixel for pixel, and IoU = common /
    union pixel count, 0 when either is empty.

    Pairs of convex quads (every rectangle) are scored by one column span per row
    (:func:`_convex_spans`); other pairs pixel by pixel (:func:`_polygon_pixels`).

    Args:
        pred_corners, gt_corners: ``(4, 2)`` or ``(N, 4, 2)``.
        chunk: pairs per vectorised block (bounds memory).

    Returns:
        ``(N,)`` float64.
    """
    a, b = _as_quads(pred_corners), _as_quads(gt_corners)
    a, b = np.broadcast_arrays(a, b)
    b = np.rint(b)
    area_a, area_b, inter = (np.zeros(len(a)) for _ in range(3))
    convex = (_weakly_convex(a) & _weakly_convex(b)) if len(a) else np.zeros(0, bool)
    idx = np.flatnonzero(convex)
    for s0 in range(0, len(idx), chunk):
        sel = idx[s0:s0 + chunk]
        rows = _pair_rows(a[sel], b[sel])
        lo_a, hi_a = _convex_spans(a[sel], rows)
        lo_b, hi_b = _convex_spans(b[sel], rows)
        area_a[sel] = np.maximum(hi_a - lo_a + 1, 0).sum(1)
        area_b[sel] = np.maximum(hi_b - lo_b + 1, 0).sum(1)
        both = (hi_a >= lo_a) & (hi_b >= lo_b)
        inter[sel] = np.where(both, np.maximum(np.minimum(hi_a, hi_b) - np.maximum(lo_a, lo_b) + 1, 0), 0).sum(1)
    for i in np.flatnonzero(~convex):
        pa, pb = _polygon_pixels(a[i]), _polygon_pixels(b[i])
        area_a[i], area_b[i], inter[i] = len(pa), len(pb), len(pa & pb)
    union = area_a + area_b - inter
    ok = (area_a > 0) & (area_b > 0) & (union > 0)
    return np.where(ok, inter / np.maximum(union, 1), 0.0)


def grasps_corners(grasps: Sequence[Grasp2D]) -> np.ndarray:
    """``(N, 4, 2)`` corners of a sequence of grasps."""
    return GraspArray.from_grasps(grasps).corners()
