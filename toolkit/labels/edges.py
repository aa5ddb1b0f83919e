"""Straight-edge and corner features of an object outline (the feature-detection paper's classes).

The paper's detector learns two oriented classes (feature-detection-grasping, Sec. 2.2):

* ``edge`` (class 0): a straight stretch of the outline. Its box is centred on the stretch's
  midpoint, ``w`` = its length, ``h`` = ``edge_thickness_px``, ``angle_rad`` = its direction.
* ``corner`` (class 1): a sharp *or rounded* corner. Its box is a square of side
  ``corner_size_px`` centred on the corner, ``angle_rad`` = the direction of the bisector of the
  turn (the mean of the outward normals of the two stretches that meet there).

How the outline is cut (all thresholds are :class:`EdgeConfig` fields, defaults in
``configs/convert/edges.yaml``):

1. The outer contour of the mask's largest component (pixel-centre chain, ``CHAIN_APPROX_NONE``).
2. Split: Ramer-Douglas-Peucker (``cv2.approxPolyDP``) with ``split_eps_px`` cuts it into
   nearly straight pieces.
3. Merge: neighbouring pieces whose directions differ by at most ``merge_angle_deg`` and whose
   union still fits one line (``cv2.fitLine``) within ``merge_tol_px`` are joined, repeatedly;
   a piece of at most ``merge_skip_px`` between two such neighbours (a one-pixel bump) joins
   them too.
4. Edges: pieces at least ``min_edge_len_px`` long whose RMS distance to their fitted line is at
   most ``max_edge_rms_px`` and whose bow (sagitta of a parabola fitted to the offsets) is at
   most ``max_edge_sag_px`` or implies a radius of at least ``min_edge_radius_px``. A smooth curve cut at ``split_eps_px`` gives chords of length about
   ``2 * sqrt(2 r eps)`` that turn by ``chord / r`` from one to the next, so discs up to a radius
   of about ``min_edge_len_px**2 / (8 * split_eps_px)`` give no edge by length alone. Digitised
   circles also have flat runs (at 0, 45 and 90 degrees); a short straight piece that lies on
   one circle together with its two neighbours, or with as much outline again around it (a
   round end's flat run between two long sides) (algebraic circle fit, radius at most
   ``arc_max_radius_px``, RMS at most ``arc_fit_rms_px``) is such a run and is not an edge either.
5. Corners: between two consecutive edges the outline turns by the angle between their
   directions. If that turn is at least ``corner_min_turn_deg`` and the stretch of outline in
   between is at most ``max_corner_span_px`` long, the stretch is a corner: sharp when it is
   shorter than ``corner_size_px / 2`` and the two edge lines meet beside it (the box sits
   there), curved otherwise (the box sits at the arc-length middle of the bend, on the outline). A curved
   bend turning more than ``curved_max_turn_deg`` (a lying cylinder's round end) is no corner.
   Away from edges, single vertices that turn by at least ``sharp_turn_deg`` between pieces at
   least ``min_edge_len_px / 2`` long are sharp corners too (irregular outlines); where the
   outline leaves an edge's end with a concentrated turn of at least ``junction_turn_deg`` (the
   turn of the chord over the next ``corner_size_px / 2`` of outline, less the share a steady
   bend would give, measured from the chord three times as long: a lying cylinder's side meeting
   its thin elliptic end, or a bar's square end) the edge's end is a corner unless one lies
   within ``kink_merge_px``; a side running tangentially into a round end gives none. A disc,
   having no edges and no sharp vertex, gives no feature at all.

Everything is deterministic numpy/OpenCV; a 640x480 mask takes well under a millisecond per
hundred contour points.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from toolkit.config import num
from toolkit.geometry import OrientedBox, line_intersection, wrap_angle

__all__ = ["EdgeConfig", "FEATURE_CLASS_NAMES", "extract_features", "outline", "Piece"]

FEATURE_CLASS_NAMES = ["edge", "corner"]
EDGE_CLASS, CORNER_CLASS = 0, 1


@dataclass(frozen=True)
class EdgeConfig:
    """Feature-extraction thresholds (``configs/convert/edges.yaml``, section ``edges``).

    Attributes:
        split_eps_px: RDP tolerance that cuts the contour into straight pieces.
        merge_angle_deg: neighbouring pieces closer in direction than this may merge.
        merge_tol_px: a merged piece must fit one line within this (max distance).
        merge_skip_px: a piece this short between two collinear ones (a one-pixel bump) is
            merged together with both.
        min_edge_len_px: shorter straight pieces are not edges.
        max_edge_rms_px: an edge's RMS distance to its line.
        max_edge_sag_px: a stretch bowing at most this is straight whatever its length.
        min_edge_radius_px: a stretch bowing more is still an edge when the circle its bow
            implies (``L^2 / (8 sag)``) is at least this large: a long, barely curved side
            (a tapered flashlight) is an edge, the elliptic end of a lying can or a large
            disc's rim is not.
        edge_thickness_px: ``h`` of an edge box.
        corner_size_px: side of a corner box.
        corner_min_turn_deg: least turn between two edges that makes a corner.
        curved_max_turn_deg: a curved stretch between two edges turning more than this (the
            round end of a lying cylinder, ~180 degrees) is no corner.
        max_corner_span_px: longest outline stretch between two edges that is one corner.
        sharp_turn_deg: least turn of a single vertex (away from edges) that makes a corner.
        arc_check_max_len_px: straight pieces shorter than this are checked for lying on one
            circle with their neighbours (then they are an arc's flat run, not an edge).
        arc_max_radius_px: circles larger than this count as straight.
        arc_fit_rms_px: RMS distance within which the piece and its neighbours are one circle
            (a digitised circle stays within about 0.3 px RMS).
        junction_turn_deg: where the outline leaves an edge's end with a concentrated turn
            of at least this (:func:`_kink_turn`: a cylinder's side meeting its thin elliptic
            end), the edge's end is a sharp corner.
        kink_merge_px: such an edge-end corner is not added within this of a corner already
            found (``truth.corner_merge_px`` of the synthetic truth: corners closer are one).
        min_area_px: masks smaller than this give no features.
        smooth_sigma_px: Gaussian smoothing of the mask before tracing (0 = none); evens out
            ragged outlines of segmented masks at the cost of slightly rounder sharp corners.
    """

    split_eps_px: float = num(1.0, 0.01, 1000.0)
    merge_angle_deg: float = num(12.0, 0.0, 90.0)
    merge_tol_px: float = num(1.6, 0.0, 1000.0)
    merge_skip_px: float = num(6.0, 0.0, 1000.0)
    min_edge_len_px: float = num(16.0, 0.0, 1e5)
    max_edge_rms_px: float = num(0.9, 0.0, 1000.0)
    max_edge_sag_px: float = num(0.6, 0.0, 1000.0)
    min_edge_radius_px: float = num(300.0, 0.0, 1e7)
    edge_thickness_px: float = num(8.0, 0.1, 1000.0)
    corner_size_px: float = num(16.0, 0.1, 1000.0)
    corner_min_turn_deg: float = num(25.0, 0.0, 180.0)
    curved_max_turn_deg: float = num(135.0, 0.0, 180.0)
    max_corner_span_px: float = num(60.0, 0.0, 1e5)
    sharp_turn_deg: float = num(55.0, 0.0, 180.0)
    arc_check_max_len_px: float = num(60.0, 0.0, 1e5)
    arc_max_radius_px: float = num(400.0, 0.0, 1e7)
    arc_fit_rms_px: float = num(0.45, 0.0, 1000.0)
    junction_turn_deg: float = num(35.0, 0.0, 180.0)
    kink_merge_px: float = num(6.0, 0.0, 1000.0)
    min_area_px: int = num(30, 0, None)
    smooth_sigma_px: float = num(0.0, 0.0, 50.0)


@dataclass(frozen=True)
class Piece:
    """A stretch of the closed contour between vertex indices ``i0`` and ``i1`` (inclusive).

    Attributes:
        i0, i1: contour indices; ``i1`` may exceed ``N`` (wraps around).
        p0, p1: ``(2,)`` endpoints projected on the fitted line (pixels).
        direction_rad: direction of travel ``p0 -> p1`` in ``(-pi, pi]`` (not wrapped).
        length_px: ``|p1 - p0|``.
        rms_px: RMS distance of the stretch's points to the line.
        max_dev_px: largest distance.
        sag_px: bow of the stretch (parabola fitted to its offsets from the line: the offset of
            the middle relative to the ends); an arc bows, a straight edge does not.
    """

    i0: int
    i1: int
    p0: np.ndarray
    p1: np.ndarray
    direction_rad: float
    length_px: float
    rms_px: float
    max_dev_px: float
    sag_px: float = 0.0

    @property
    def midpoint(self) -> np.ndarray:
        return (self.p0 + self.p1) / 2.0


def outline(mask: np.ndarray) -> np.ndarray:
    """Outer contour of the largest component: ``(H, W)`` bool -> ``(N, 2)`` float64 pixels.

    The points are the centres of the boundary pixels in the toolkit's convention (pixel
    ``(col, row)`` has its centre at ``(col + 0.5, row + 0.5)``), in OpenCV's traversal order.
    Returns ``(0, 2)`` for an empty mask.
    """
    m = np.ascontiguousarray(mask, dtype=np.uint8)
    contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return np.zeros((0, 2))
    c = max(contours, key=cv2.contourArea)
    return c.reshape(-1, 2).astype(np.float64) + 0.5


def _fit_piece(pts: np.ndarray, closed: np.ndarray, i0: int, i1: int) -> Piece:
    """Fit a line to ``closed[i0 : i1 + 1]`` (``closed`` is the contour repeated twice)."""
    seg = closed[i0:i1 + 1]
    if len(seg) < 2:
        seg = np.vstack([seg, seg])
    vx, vy, x0, y0 = cv2.fitLine(seg.astype(np.float32), cv2.DIST_L2, 0, 0.01, 0.01).reshape(-1)
    u = np.array([vx, vy], dtype=np.float64)
    c = np.array([x0, y0], dtype=np.float64)
    if np.dot(seg[-1] - seg[0], u) < 0:
        u = -u
    rel = seg - c
    t = rel @ u
    n = rel @ np.array([-u[1], u[0]])
    t0, t1 = float(t.min()), float(t.max())
    return Piece(i0, i1, c + t0 * u, c + t1 * u, math.atan2(u[1], u[0]), t1 - t0,
                 float(np.sqrt(np.mean(n * n))), float(np.abs(n).max()), _sagitta(t, n))


def _sagitta(t: np.ndarray, n: np.ndarray) -> float:
    """Bow of a piece: ``|a| (L/2)^2`` of the parabola ``n = a t^2 + b t + c`` fitted to the
    normal offsets ``n`` at positions ``t`` along the line (0 for fewer than 5 points)."""
    if len(t) < 5:
        return 0.0
    tc = t - t.mean()
    half = (tc.max() - tc.min()) / 2.0
    if half <= 0:
        return 0.0
    x = tc / half
    a = np.column_stack([x * x, x, np.ones_like(x)])
    coef, *_ = np.linalg.lstsq(a, n, rcond=None)
    return float(abs(coef[0]))


def _vertex_indices(contour: np.ndarray, eps_px: float) -> np.ndarray:
    """Sorted contour indices of the RDP vertices of the closed contour."""
    approx = cv2.approxPolyDP(contour.astype(np.int32).reshape(-1, 1, 2), eps_px, True).reshape(-1, 2)
    lookup = {(int(x), int(y)): i for i, (x, y) in enumerate(contour.astype(np.int64))}
    idx = sorted({lookup[(int(x), int(y))] for x, y in approx if (int(x), int(y)) in lookup})
    return np.asarray(idx, dtype=np.int64)


def _turn(a_rad: float, b_rad: float) -> float:
    """Signed turn from direction ``a`` to direction ``b`` in ``(-pi, pi]``."""
    d = (b_rad - a_rad + math.pi) % (2 * math.pi) - math.pi
    return d if d != -math.pi else math.pi


def _replace_run(pieces: list[Piece], k: int, count: int, merged: Piece) -> list[Piece]:
    """``pieces`` with the ``count`` cyclically consecutive pieces from ``k`` replaced by one."""
    m = len(pieces)
    drop = {(k + j) % m for j in range(count)}
    out = [p for i, p in enumerate(pieces) if i not in drop]
    # keep contour order: insert where the run started (or at the front when it wrapped)
    pos = k if k + count <= m else 0
    pos = min(pos, len(out))
    return out[:pos] + [merged] + out[pos:]


def _pieces(contour: np.ndarray, cfg: EdgeConfig) -> list[Piece]:
    """Split and merge the closed contour into nearly straight pieces (module steps 2-3)."""
    n = len(contour)
    closed = np.vstack([contour, contour])
    idx = _vertex_indices(contour, cfg.split_eps_px)
    if len(idx) < 3:
        return []
    bounds = [(int(idx[k]), int(idx[k + 1]) if k + 1 < len(idx) else int(idx[0]) + n) for k in range(len(idx))]
    pieces = [_fit_piece(contour, closed, a, b) for a, b in bounds]
    merge_rad = math.radians(cfg.merge_angle_deg)
    changed = True
    while changed and len(pieces) > 3:
        changed = False
        # best merge first (smallest direction change) keeps the result order-independent
        order = sorted(range(len(pieces)), key=lambda k: abs(_turn(pieces[k].direction_rad,
                                                                   pieces[(k + 1) % len(pieces)].direction_rad)))
        for k in order:
            a, b = pieces[k], pieces[(k + 1) % len(pieces)]
            if abs(_turn(a.direction_rad, b.direction_rad)) > merge_rad:
                break
            j1 = b.i1 if b.i1 > a.i0 else b.i1 + n
            if j1 - a.i0 >= n:
                continue
            merged = _fit_piece(contour, closed, a.i0, j1)
            if merged.max_dev_px <= cfg.merge_tol_px:
                pieces = _replace_run(pieces, k, 2, merged)
                changed = True
                break
        if changed or len(pieces) <= 4:
            continue
        # a pixel bump splits a straight side into long - tiny - long: merge the three
        for k in range(len(pieces)):
            a, t, b = pieces[k], pieces[(k + 1) % len(pieces)], pieces[(k + 2) % len(pieces)]
            if t.length_px > cfg.merge_skip_px or abs(_turn(a.direction_rad, b.direction_rad)) > merge_rad:
                continue
            j1 = b.i1
            while j1 <= a.i0:
                j1 += n
            if j1 - a.i0 >= n:
                continue
            merged = _fit_piece(contour, closed, a.i0, j1)
            if merged.max_dev_px <= cfg.merge_tol_px:
                pieces = _replace_run(pieces, k, 3, merged)
                changed = True
                break
    # normalise indices so every i0 lies in [0, n)
    return sorted((p if p.i0 < n else Piece(p.i0 - n, p.i1 - n, p.p0, p.p1, p.direction_rad,
                                            p.length_px, p.rms_px, p.max_dev_px, p.sag_px) for p in pieces),
                  key=lambda p: p.i0)


def _to_boundary(pieces: list[Piece], contour: np.ndarray) -> list[Piece]:
    """Move the pieces' lines half a pixel outwards: from boundary-pixel centres onto the
    object's outline (pixel edges)."""
    x, y = contour[:, 0], contour[:, 1]
    area2 = float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
    sign = 1.0 if area2 > 0 else -1.0  # area2 > 0: interior on the left of travel (numbers)
    out = []
    for p in pieces:
        u = _unit(p.direction_rad)
        outward = sign * np.array([u[1], -u[0]]) * 0.5
        out.append(Piece(p.i0, p.i1, p.p0 + outward, p.p1 + outward, p.direction_rad, p.length_px,
                         p.rms_px, p.max_dev_px, p.sag_px))
    return out


def _circle_rms(pts: np.ndarray) -> tuple[float, float]:
    """Algebraic (Kasa) circle fit of ``(K, 2)`` points -> ``(radius_px, rms_px)``."""
    x, y = pts[:, 0] - pts[:, 0].mean(), pts[:, 1] - pts[:, 1].mean()
    a = np.column_stack([x, y, np.ones_like(x)])
    sol, *_ = np.linalg.lstsq(a, -(x * x + y * y), rcond=None)
    cx, cy = -sol[0] / 2, -sol[1] / 2
    r2 = cx * cx + cy * cy - sol[2]
    if r2 <= 0:
        return math.inf, math.inf
    r = math.sqrt(r2)
    res = np.hypot(x - cx, y - cy) - r
    return r, float(np.sqrt(np.mean(res * res)))


def _on_arc(contour: np.ndarray, prev: Piece, p: Piece, nxt: Piece, cfg: EdgeConfig) -> bool:
    """True when a straight piece and its two neighbours lie on one circle (a digitised disc's
    flat runs); a real edge beside rounded corners does not fit one circle with them."""
    if p.length_px >= cfg.arc_check_max_len_px:
        return False
    n = len(contour)
    idx = np.arange(prev.i0, prev.i0 + ((nxt.i1 - prev.i0) % n) + 1) % n
    if len(idx) >= 6:
        r, rms = _circle_rms(contour[idx])
        if rms <= cfg.arc_fit_rms_px and r <= cfg.arc_max_radius_px:
            return True
    # the same test on the piece and as much outline again around it (half on each side): a
    # round end's flat run between two long sides, whose neighbours are those sides
    k = p.i1 - p.i0
    idx = np.arange(p.i0 - k // 2, p.i1 + k // 2 + 1) % n
    r, rms = _circle_rms(contour[idx])
    return rms <= cfg.arc_fit_rms_px and r <= cfg.arc_max_radius_px


def _edge_flags(contour: np.ndarray, pieces: list[Piece], cfg: EdgeConfig) -> list[bool]:
    """Which pieces are edges: long and straight enough, and not a flat run of an arc."""
    flags = [p.length_px >= cfg.min_edge_len_px and p.rms_px <= cfg.max_edge_rms_px
             and (p.sag_px <= cfg.max_edge_sag_px
                  or p.length_px ** 2 / (8.0 * p.sag_px) >= cfg.min_edge_radius_px)
             for p in pieces]
    m = len(pieces)
    return [f and not _on_arc(contour, pieces[k - 1], pieces[k], pieces[(k + 1) % m], cfg)
            for k, f in enumerate(flags)]


def _unit(a_rad: float) -> np.ndarray:
    return np.array([math.cos(a_rad), math.sin(a_rad)])


def _corner_box(centre: np.ndarray, dir_in: float, dir_out: float, cfg: EdgeConfig) -> OrientedBox:
    """Square corner box; angle = bisector of the turn (difference of the two directions)."""
    b = _unit(dir_out) - _unit(dir_in)
    ang = math.atan2(b[1], b[0]) if np.hypot(*b) > 1e-9 else dir_in + math.pi / 2
    return OrientedBox(float(centre[0]), float(centre[1]), cfg.corner_size_px, cfg.corner_size_px,
                       wrap_angle(ang), CORNER_CLASS, 1.0, "corner")


def _edge_box(p: Piece, cfg: EdgeConfig) -> OrientedBox:
    m = p.midpoint
    return OrientedBox(float(m[0]), float(m[1]), float(p.length_px), cfg.edge_thickness_px,
                       wrap_angle(p.direction_rad), EDGE_CLASS, 1.0, "edge")


def _span_length(contour: np.ndarray, i0: int, i1: int) -> float:
    """Arc length of the closed contour from index ``i0`` to ``i1`` (``i1 >= i0``, may wrap)."""
    n = len(contour)
    idx = np.arange(i0, i1 + 1) % n
    seg = contour[idx]
    return float(np.sum(np.linalg.norm(np.diff(seg, axis=0), axis=1))) if len(seg) > 1 else 0.0


def _corner_between(contour: np.ndarray, a: Piece, b: Piece, cfg: EdgeConfig) -> OrientedBox | None:
    """The corner where edge ``a`` hands over to the next edge ``b`` (None if no corner)."""
    n = len(contour)
    turn = _turn(a.direction_rad, b.direction_rad)
    if abs(turn) < math.radians(cfg.corner_min_turn_deg):
        return None
    j0, j1 = a.i1, b.i0 if b.i0 >= a.i1 else b.i0 + n
    span = _span_length(contour, j0, j1)
    if span > cfg.max_corner_span_px:
        return None
    meet = line_intersection(a.p1, _unit(a.direction_rad), b.p0, _unit(b.direction_rad))
    near = cfg.corner_size_px / 2.0
    if span <= near and meet is not None and max(np.hypot(*(meet - contour[j0 % n])),
                                                 np.hypot(*(meet - contour[j1 % n]))) <= near:
        centre = meet  # the edges' lines meet at the short stretch: a sharp corner (or spike)
    elif abs(turn) > math.radians(cfg.curved_max_turn_deg) + 1e-9:
        return None
    else:
        pts = contour[np.arange(j0, j1 + 1) % n]
        cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        centre = pts[int(np.argmin(np.abs(cum - cum[-1] / 2.0)))]
    return _corner_box(centre, a.direction_rad, b.direction_rad, cfg)


def _walk(contour: np.ndarray, start: int, step: int, lengths_px) -> list[np.ndarray]:
    """The contour points about each of ``lengths_px`` (ascending) of arc length from index
    ``start`` (``step`` +-1), in one pass."""
    n = len(contour)
    acc, i = 0.0, start
    out: list[np.ndarray] = []
    for _ in range(n - 1):
        j = i + step
        acc += float(np.hypot(*(contour[j % n] - contour[i % n])))
        i = j
        while len(out) < len(lengths_px) and acc >= lengths_px[len(out)]:
            out.append(contour[i % n])
        if len(out) == len(lengths_px):
            return out
    return out + [contour[i % n]] * (len(lengths_px) - len(out))


def _kink_turn(contour: np.ndarray, start: int, step: int, dir_rad: float, near_px: float) -> float:
    """Turn concentrated where the outline leaves an edge end (radians, signed as travelled).

    The chord from the end to the point ``s`` px along the outline turns, relative to the edge,
    by about ``tau + kappa s / 2`` for a kink ``tau`` followed by a bend of curvature ``kappa``.
    Two chords (``near_px`` and ``3 near_px``) cancel the bend: ``tau ~ 1.5 (t1 - t3 / 3)``. A
    cylinder's side meeting a thin elliptic end is a kink; a side running tangentially into a
    round end (a fat ellipse, a handle's tip) is none, however tight the round end.
    """
    p0 = contour[start % len(contour)]
    turns = []
    for q in _walk(contour, start, step, (near_px, 3.0 * near_px)):
        d = math.atan2(q[1] - p0[1], q[0] - p0[0]) if step > 0 else math.atan2(p0[1] - q[1], p0[0] - q[0])
        turns.append(_turn(dir_rad, d) if step > 0 else _turn(d, dir_rad))
    return 1.5 * (turns[0] - turns[1] / 3.0)


def _edge_end_kinks(contour: np.ndarray, p: Piece, cfg: EdgeConfig) -> list[tuple[np.ndarray, float, float]]:
    """Kinks at the two ends of edge ``p``: where the outline leaves the edge's direction with a
    concentrated turn of at least ``junction_turn_deg`` (:func:`_kink_turn`, near chord
    ``corner_size_px / 2``).

    Returns:
        ``(centre, direction_in_rad, direction_out_rad)`` per kink (centre = the edge's end).
    """
    out = []
    thr = math.radians(cfg.junction_turn_deg)
    look = cfg.corner_size_px / 2.0
    u = p.direction_rad
    t_fwd = _kink_turn(contour, p.i1, +1, u, look)
    if abs(t_fwd) >= thr:
        out.append((p.p1, u, u + t_fwd))
    t_back = _kink_turn(contour, p.i0, -1, u, look)
    if abs(t_back) >= thr:
        out.append((p.p0, u - t_back, u))
    return out


def extract_features(mask: np.ndarray, config: EdgeConfig | None = None) -> list[OrientedBox]:
    """Edge and corner boxes of the mask's outline (module docstring).

    Args:
        mask: ``(H, W)`` bool object mask.
        config: thresholds.

    Returns:
        Edges first (in contour order), then corners; class ids 0 (``edge``) / 1 (``corner``).
    """
    cfg = config or EdgeConfig()
    mask = np.asarray(mask, dtype=bool)
    if mask.sum() < cfg.min_area_px:
        return []
    if cfg.smooth_sigma_px > 0:
        blurred = cv2.GaussianBlur(mask.astype(np.float32), (0, 0), cfg.smooth_sigma_px)
        mask = blurred >= 0.5
    contour = outline(mask)
    if len(contour) < 8:
        return []
    pieces = _pieces(contour, cfg)
    if not pieces:
        return []
    pieces = _to_boundary(pieces, contour)
    is_edge = _edge_flags(contour, pieces, cfg)
    edges = [p for p, e in zip(pieces, is_edge) if e]
    boxes = [_edge_box(p, cfg) for p in edges]
    corners: list[OrientedBox] = []
    if len(edges) >= 2:
        for k, a in enumerate(edges):
            b = edges[(k + 1) % len(edges)]
            c = _corner_between(contour, a, b, cfg)
            if c is not None:
                corners.append(c)
    # kinks where an edge meets a curve (a lying cylinder's side meeting its elliptic end)
    for p in edges:
        for centre, d_in, d_out in _edge_end_kinks(contour, p, cfg):
            if not any(np.hypot(c.cx - centre[0], c.cy - centre[1]) < cfg.kink_merge_px for c in corners):
                corners.append(_corner_box(centre, d_in, d_out, cfg))
    # sharp vertices inside non-edge stretches (irregular outlines)
    sharp = math.radians(cfg.sharp_turn_deg)
    m = len(pieces)
    for k in range(m):
        a, b = pieces[k], pieces[(k + 1) % m]
        if is_edge[k] or is_edge[(k + 1) % m]:
            continue  # handled above
        if min(a.length_px, b.length_px) < cfg.min_edge_len_px / 2.0:
            continue
        if abs(_turn(a.direction_rad, b.direction_rad)) >= sharp:
            centre = line_intersection(a.p1, _unit(a.direction_rad), b.p0, _unit(b.direction_rad))
            if centre is None:
                continue
            if any(np.hypot(c.cx - centre[0], c.cy - centre[1]) < cfg.corner_size_px / 2 for c in corners):
                continue
            corners.append(_corner_box(centre, a.direction_rad, b.direction_rad, cfg))
    return boxes + corners
