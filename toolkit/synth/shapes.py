"""Parametric household-like objects: meshes plus the grasp knowledge that comes with each shape.

Every shape class is a builder ``f(params, res) -> ObjectModel`` in :data:`SHAPES`. The object
frame has z up, the object resting on the table plane ``z = 0``, centred on the z axis; the
scene places it with a yaw rotation and a translation on the table. Grasp candidates are
top-down parallel-jaw grasps given in the object frame as a centre point and a horizontal
closing direction; the image-space rectangle is derived later from the exact silhouette
(:mod:`toolkit.synth.truth`).

``res(radius_m) -> int`` tells a builder how many vertices a circle of that radius needs for
chords of about ``truth.chord_px`` pixels in the image.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import shapely

from toolkit.synth import meshes as M


@dataclass(frozen=True)
class GraspCandidate:
    """A top-down grasp in the object frame: ``point_m`` (3,), horizontal unit ``dir`` (3,)."""

    point_m: tuple[float, float, float]
    dir: tuple[float, float, float]
    kind: str


@dataclass
class ObjectModel:
    """A built object: mesh parts and the truth the generator derives grasps from.

    Attributes:
        parts: meshes in the object frame.
        grasps: positive grasp candidates, preferred first.
        long_axis: unit (3,) direction of an elongated object's long axis, or None.
        symmetric: rotationally symmetric about z (a rotated grasp is still a grasp).
        handle: for a mug, the grasp across its handle (a negative), else None.
        height_m: height above the table.
        radius_m: radius of the footprint's bounding circle.
        flat_parts: the last ``flat_parts`` parts lie flat on the table (a strap): no grasp
            closes on them, and a jaw may come down over them (the truth's chords and jaw
            clearance are taken on the other parts' silhouette).
    """

    parts: list[M.Part]
    grasps: list[GraspCandidate]
    long_axis: tuple[float, float, float] | None = None
    symmetric: bool = False
    handle: GraspCandidate | None = None
    height_m: float = 0.0
    radius_m: float = 0.0
    info: dict = field(default_factory=dict)
    flat_parts: int = 0


Res = Callable[[float], int]
X, Y = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)


def _g(x: float, y: float, z: float, u, kind: str) -> GraspCandidate:
    u = np.asarray(u, dtype=float)[:2]
    u = u / np.linalg.norm(u)
    return GraspCandidate((float(x), float(y), float(z)), (float(u[0]), float(u[1]), 0.0), kind)


def _dirs(n: int, phase: float = 0.0) -> list[tuple[float, float]]:
    return [(math.cos(phase + k * math.pi / n), math.sin(phase + k * math.pi / n)) for k in range(n)]


# --------------------------------------------------------------------------------------------
# grasps on extruded outlines


def _chord_through(poly, point, u, reach: float = 1.0):
    """The piece of the line ``point + s u`` inside ``poly`` that contains ``point``: (a, b) or None."""
    p, u = np.asarray(point, float), np.asarray(u, float)
    line = shapely.LineString([p - reach * u, p + reach * u])
    inter = poly.intersection(line)
    pieces = getattr(inter, "geoms", [inter])
    pt = shapely.Point(p)
    for piece in pieces:
        if piece.geom_type == "LineString" and not piece.is_empty and piece.distance(pt) < 1e-9:
            c = np.asarray(piece.coords)
            return c[0], c[-1]
    return None


def polygon_grasps(outline_xy, z: float, tol_deg: float = 12.0, min_edge_m: float = 0.01,
                   max_n: int = 8) -> list[GraspCandidate]:
    """Antipodal grasps of an extruded outline at height ``z``.

    1. Pairs of edges whose outward normals are antiparallel within ``tol_deg`` and whose
       extents overlap: closing along the mean normal at the overlap's middle (and quarters when
       the overlap is long), kind ``parallel_faces``.
    2. Otherwise for each edge the vertex farthest from it, when its foot lies on the edge:
       closing from the vertex to the edge (``vertex_face``).
    3. Otherwise the two narrowest chords through the centroid (``narrowest``).

    Only grasps whose contact segment lies inside the outline are kept.
    """
    xy = M.ccw(outline_xy)
    poly = shapely.Polygon(xy)
    inside = poly.buffer(1e-7)
    a, b = xy, np.roll(xy, -1, axis=0)
    d = b - a
    length = np.linalg.norm(d, axis=1)
    normal = np.column_stack([d[:, 1], -d[:, 0]]) / np.maximum(length, 1e-12)[:, None]
    long_edges = np.flatnonzero(length >= min_edge_m)
    cos_tol = math.cos(math.radians(tol_deg))
    out: list[tuple[float, GraspCandidate]] = []
    for ii, i in enumerate(long_edges):
        for j in long_edges[ii + 1:]:
            if float(normal[i] @ normal[j]) > -cos_tol:
                continue
            u = normal[i] - normal[j]
            u /= np.linalg.norm(u)
            t = np.array([-u[1], u[0]])
            si = sorted([float(a[i] @ t), float(b[i] @ t)])
            sj = sorted([float(a[j] @ t), float(b[j] @ t)])
            lo, hi = max(si[0], sj[0]), min(si[1], sj[1])
            if hi - lo < 0.006:
                continue
            fracs = (0.5,) if hi - lo < 0.05 else (0.5, 0.22, 0.78)
            for f in fracs:
                s = lo + f * (hi - lo)
                ci = a[i] + d[i] * (s - float(a[i] @ t)) / float(d[i] @ t)
                cj = a[j] + d[j] * (s - float(a[j] @ t)) / float(d[j] @ t)
                chord = _chord_through(poly, 0.5 * (ci + cj), u)
                if chord is None:
                    continue
                p0, p1 = chord
                ends = sorted([float(np.linalg.norm(p0 - ci)), float(np.linalg.norm(p1 - ci))])
                if ends[0] > 1e-6 or abs(float(np.linalg.norm(p1 - p0)) - float(np.linalg.norm(cj - ci))) > 1e-6:
                    continue  # another part of the outline lies between the two faces
                c = 0.5 * (p0 + p1)
                out.append((float(np.linalg.norm(p1 - p0)) + (0.0 if f == 0.5 else 1.0),
                            _g(c[0], c[1], z, u, "parallel_faces")))
    if not out:
        for i in range(len(xy)):
            dist = (xy - a[i]) @ normal[i]  # <= 0 inside
            k = int(np.argmin(dist))
            foot = xy[k] - dist[k] * normal[i]
            s = float((foot - a[i]) @ d[i]) / max(length[i] ** 2, 1e-12)
            if not (0.15 <= s <= 0.85) or length[i] < min_edge_m:
                continue
            if inside.contains(shapely.LineString([xy[k], foot])):
                c = 0.5 * (xy[k] + foot)
                out.append((-float(dist[k]), _g(c[0], c[1], z, normal[i], "vertex_face")))
    if not out:
        cen = np.asarray(poly.centroid.coords[0])
        for u in _dirs(12):
            chord = _chord_through(poly, cen, u)
            if chord is not None:
                c = 0.5 * (chord[0] + chord[1])
                out.append((float(np.linalg.norm(chord[1] - chord[0])), _g(c[0], c[1], z, u, "narrowest")))
        out = sorted(out, key=lambda t: t[0])[:2]
    out.sort(key=lambda t: t[0])
    return [g for _, g in out[:max_n]]


def _principal_axis(xy: np.ndarray, min_aspect: float = 1.3):
    c = xy - xy.mean(axis=0)
    w, v = np.linalg.eigh(c.T @ c)
    if w[1] < min_aspect ** 2 * max(w[0], 1e-12):
        return None
    ax = v[:, 1]
    return (float(ax[0]), float(ax[1]), 0.0)


def _centred(xy: np.ndarray) -> np.ndarray:
    cen = np.asarray(shapely.Polygon(xy).centroid.coords[0])
    return xy - cen


def _extruded_object(xy: np.ndarray, h: float, info: dict, tol_deg: float = 12.0,
                     min_edge_m: float = 0.01) -> ObjectModel:
    xy = M.ccw(_centred(np.asarray(xy, float)))
    return ObjectModel(
        parts=[M.extrude(xy, 0.0, h)],
        grasps=polygon_grasps(xy, 0.5 * h, tol_deg, min_edge_m),
        long_axis=_principal_axis(xy),
        height_m=h,
        radius_m=float(np.linalg.norm(xy, axis=1).max()),
        info=info,
    )


# --------------------------------------------------------------------------------------------
# builders


def box(p: dict, res: Res, rng: np.random.Generator) -> ObjectModel:
    """Box lying flat (remote, phone, book): ``length_m`` x ``width_m`` x ``height_m``."""
    L, W, H = p["length_m"], p["width_m"], p["height_m"]
    xy = np.array([[-L / 2, -W / 2], [L / 2, -W / 2], [L / 2, W / 2], [-L / 2, W / 2]])
    obj = _extruded_object(xy, H, {"outline": "rectangle"})
    obj.long_axis = X
    return obj


def _lying_cylinder(r: float, L: float, res: Res) -> M.Part:
    local = M.extrude(M.circle(r, res(r)), -L / 2, L / 2)
    R = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])  # local z -> x, x -> y, y -> z
    T = np.eye(4)
    T[:3, :3] = R
    T[2, 3] = r
    return local.transformed(T)


def cylinder_lying(p: dict, res: Res, rng: np.random.Generator) -> ObjectModel:
    """Cylinder on its side along x (marker, can): grasps across the axis at three places."""
    r, L = p["radius_m"], p["length_m"]
    xs = (0.0, -0.28 * L, 0.28 * L)
    return ObjectModel([_lying_cylinder(r, L, res)], [_g(x, 0, r, Y, "across_axis") for x in xs],
                       long_axis=X, height_m=2 * r, radius_m=math.hypot(L / 2, r))


def stick(p: dict, res: Res, rng: np.random.Generator) -> ObjectModel:
    """Thin lying cylinder (pen): grasps across it at four places."""
    obj = cylinder_lying(p, res, rng)
    obj.grasps = [_g(x * p["length_m"], 0, p["radius_m"], Y, "across_axis") for x in (0.0, -0.25, 0.25, 0.1)]
    return obj


def cylinder_standing(p: dict, res: Res, rng: np.random.Generator) -> ObjectModel:
    """Upright open cup/bottle (4 mm wall, closed bottom): grasps through the centre."""
    r, h = p["radius_m"], p["height_m"]
    wall = min(0.004, 0.15 * r)
    parts = [M.tube(r, r - wall, h, res(r)), M.extrude(M.circle(r - wall, res(r)), 0.0, wall)]
    parts = [M.Part(q.V, q.F, q.N, convex=True) for q in parts]  # walls hide the inside: hull silhouette
    phase = float(rng.uniform(0, math.pi))
    return ObjectModel(parts, [_g(0, 0, h, u, "through_centre") for u in _dirs(4, phase)],
                       symmetric=True, height_m=h, radius_m=r, info={"open_top": True})


def bottle(p: dict, res: Res, rng: np.random.Generator) -> ObjectModel:
    """Closed bottle: body to 72 % of ``height_m``, then a neck of 38 % of the radius; grasps
    through the body's centre."""
    r, h = p["radius_m"], p["height_m"]
    body = M.extrude(M.circle(r, res(r)), 0.0, 0.72 * h)
    neck = M.extrude(M.circle(0.38 * r, res(0.38 * r)), 0.72 * h - 0.002, h)
    phase = float(rng.uniform(0, math.pi))
    return ObjectModel([body, neck], [_g(0, 0, 0.6 * h, u, "through_centre") for u in _dirs(4, phase)],
                       symmetric=True, height_m=h, radius_m=r)


def sphere(p: dict, res: Res, rng: np.random.Generator) -> ObjectModel:
    """Ball resting on the table: grasps through the centre in four directions."""
    r = p["radius_m"]
    n = res(r)
    phase = float(rng.uniform(0, math.pi))
    return ObjectModel([M.sphere(r, n, max(12, n // 2), (0.0, 0.0, r))],
                       [_g(0, 0, r, u, "through_centre") for u in _dirs(4, phase)],
                       symmetric=True, height_m=2 * r, radius_m=r)


def mug(p: dict, res: Res, rng: np.random.Generator) -> ObjectModel:
    """Open cup with a half-torus handle along +x: body grasps across y (away from the handle);
    the grasp across the handle is the ``handle`` negative."""
    r, h = p["radius_m"], p["height_m"]
    rh, th = min(p["handle_radius_m"], 0.42 * h), p["handle_thickness_m"]
    body = cylinder_standing({"radius_m": r, "height_m": h}, res, rng).parts
    handle = M.torus_arc((r, 0.0, h / 2), X, (0.0, 0.0, 1.0), rh, th, -math.pi / 2, math.pi / 2,
                         max(16, res(rh) // 2), res(th))
    grasps = [_g(0, 0, h, (math.cos(a), math.sin(a)), "body") for a in np.radians([90.0, 60.0, 120.0, 75.0])]
    return ObjectModel(body + [handle], grasps, handle=_g(r + rh, 0, h / 2, Y, "handle"),
                       height_m=h, radius_m=r + rh + th)


def ring(p: dict, res: Res, rng: np.random.Generator) -> ObjectModel:
    """Roll of tape (tube): pinch grasps across the wall, closing radially."""
    r, wall, h = p["radius_m"], p["wall_m"], p["height_m"]
    phase = float(rng.uniform(0, 2 * math.pi))
    rm = r - wall / 2
    grasps = [_g(rm * math.cos(a), rm * math.sin(a), h, (math.cos(a), math.sin(a)), "wall_pinch")
              for a in phase + np.arange(4) * math.pi / 2]
    return ObjectModel([M.tube(r, r - wall, h, res(r))], grasps, symmetric=True, height_m=h, radius_m=r)


def prism(p: dict, res: Res, rng: np.random.Generator) -> ObjectModel:
    """Triangular block on its triangle face (random triangle inside ``radius_m``)."""
    r, h = p["radius_m"], p["height_m"]
    ang = np.array([0.0, 2 * math.pi / 3, 4 * math.pi / 3]) + rng.uniform(-0.35, 0.35, 3)
    rad = r * rng.uniform(0.85, 1.0, 3)
    xy = np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])
    return _extruded_object(xy, h, {"outline": "triangle"})


def l_shape(p: dict, res: Res, rng: np.random.Generator) -> ObjectModel:
    """L-shaped bracket: arms ``length_m`` and 55-95 % of it, ``width_m`` wide."""
    L, W, H = p["length_m"], p["width_m"], p["height_m"]
    L2 = L * float(rng.uniform(0.55, 0.95))
    xy = np.array([[0, 0], [L, 0], [L, W], [W, W], [W, L2], [0, L2]], dtype=float)
    return _extruded_object(xy, H, {"outline": "L", "arm2_m": L2})


def ellipse(p: dict, res: Res, rng: np.random.Generator) -> ObjectModel:
    """Oval extrusion (soap): grasps across the minor axis, and across the major one."""
    a, b, h = p["length_m"] / 2, p["width_m"] / 2, p["height_m"]
    xy = M.ellipse(a, b, res(a))
    grasps = [_g(x * a, 0, h / 2, Y, "across_minor") for x in (0.0, -0.3, 0.3)]
    grasps.append(_g(0, 0, h / 2, X, "across_major"))
    return ObjectModel([M.extrude(xy, 0.0, h)], grasps, long_axis=X, height_m=h, radius_m=a)


def spoon(p: dict, res: Res, rng: np.random.Generator) -> ObjectModel:
    """Flat handle plus an oval bowl at +x: grasps across the handle (and the bowl)."""
    L, w, h, bowl = p["length_m"], p["width_m"], p["height_m"], p["bowl_m"]
    x0, x1 = -L / 2, L / 2 - 0.8 * bowl
    handle = np.array([[x0, -w / 2], [x1, -w / 2], [x1, w / 2], [x0, w / 2]])
    ba, bb = bowl / 2, 0.36 * bowl
    bowl_xy = M.ellipse(ba, bb, res(ba)) + np.array([L / 2 - ba, 0.0])
    parts = [M.extrude(handle, 0.0, h), M.extrude(bowl_xy, 0.0, 1.6 * h)]
    grasps = [_g(x0 + f * (x1 - x0), 0, h / 2, Y, "across_handle") for f in (0.45, 0.25, 0.65)]
    grasps.append(_g(L / 2 - ba, 0, 0.8 * h, Y, "across_bowl"))
    return ObjectModel(parts, grasps, long_axis=X, height_m=1.6 * h, radius_m=L / 2)


def convex_polygon(p: dict, res: Res, rng: np.random.Generator) -> ObjectModel:
    """Irregular convex block: hull of random points, 5-8 sided after merging short sides."""
    r, h = p["radius_m"], p["height_m"]
    k = int(rng.integers(5, 9))
    ang = np.sort(rng.uniform(0, 2 * math.pi, 3 * k))
    pts = np.column_stack([np.cos(ang), np.sin(ang)]) * (r * rng.uniform(0.7, 1.0, 3 * k))[:, None]
    hull = np.asarray(shapely.MultiPoint(pts).convex_hull.exterior.coords)[:-1]
    hull = _drop_short_edges(hull, 0.2 * r)
    return _extruded_object(hull, h, {"outline": "convex", "vertices": len(hull)})


def nonconvex_polygon(p: dict, res: Res, rng: np.random.Generator) -> ObjectModel:
    """Irregular star-shaped (non-convex) block with 4-6 points; caps by ear clipping."""
    r, h = p["radius_m"], p["height_m"]
    k = int(rng.integers(4, 7))
    ang = 2 * math.pi * (np.arange(2 * k) + rng.uniform(-0.2, 0.2, 2 * k)) / (2 * k)
    rad = np.where(np.arange(2 * k) % 2 == 0, rng.uniform(0.8, 1.0, 2 * k), rng.uniform(0.45, 0.7, 2 * k)) * r
    xy = np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])
    return _extruded_object(xy, h, {"outline": "star", "vertices": len(xy)}, tol_deg=15.0, min_edge_m=0.008)


def rounded_rect(p: dict, res: Res, rng: np.random.Generator) -> ObjectModel:
    """Rounded rectangle extrusion (sponge): the outline has curved corners."""
    L, W, H, rc = p["length_m"], p["width_m"], p["height_m"], p["corner_radius_m"]
    rc = min(rc, 0.45 * W)
    n_arc = max(4, res(rc) // 4)
    obj = _extruded_object(M.rounded_rect(L, W, rc, n_arc), H, {"outline": "rounded_rect", "corner_radius_m": rc})
    obj.long_axis = X
    return obj


def tall_box(p: dict, res: Res, rng: np.random.Generator) -> ObjectModel:
    """Tall printed box standing on its base (cereal, tea, medicine box), seen in perspective:
    the image shows its top and one or two sides. A top-down hand closes across the top face, so
    the grasps sit at ``z = height`` and ``info["top_face_outline"]`` gives that face (the truth's
    chords are taken on its projection, not on the whole silhouette)."""
    L, W, H = p["length_m"], p["width_m"], p["height_m"]
    xy = np.array([[-L / 2, -W / 2], [L / 2, -W / 2], [L / 2, W / 2], [-L / 2, W / 2]])
    obj = _extruded_object(xy, H, {"outline": "rectangle", "top_face_outline": M.ccw(xy)})
    obj.grasps = polygon_grasps(xy, H)
    obj.long_axis = X
    return obj


def _strap(x_left: float, x_right: float, y0: float, reach: float, band: float, n: int) -> np.ndarray:
    """Outline ``(K, 2)`` of a flat U-shaped strap: from ``(x_left, y0)`` round to ``(x_right,
    y0)`` through ``y0 - reach``, ``band`` wide (half an ellipse, inner and outer edge)."""
    cx, a = 0.5 * (x_left + x_right), 0.5 * (x_right - x_left)
    t = np.linspace(math.pi, 2 * math.pi, n)
    outer = np.column_stack([cx + (a + band / 2) * np.cos(t), y0 + (reach + band / 2) * np.sin(t)])
    inner = np.column_stack([cx + (a - band / 2) * np.cos(t), y0 + (reach - band / 2) * np.sin(t)])
    return M.ccw(np.concatenate([outer, inner[::-1]]))


def hairbrush(p: dict, res: Res, rng: np.random.Generator) -> ObjectModel:
    """Hairbrush: a straight handle (-x) and a wider, taller oval head (+x). Grasps across the
    handle only (the head's bristles are no grasp); not convex, the centroid near the neck."""
    L, w, h = p["length_m"], p["width_m"], p["height_m"]
    hl, hw = p["head_m"], p["head_width_m"]
    x0, x1 = -L / 2, L / 2 - 0.85 * hl
    handle = np.array([[x0, -w / 2], [x1, -w / 2], [x1, w / 2], [x0, w / 2]])
    head = M.ellipse(hl / 2, hw / 2, res(hl / 2)) + np.array([L / 2 - hl / 2, 0.0])
    parts = [M.extrude(handle, 0.0, h), M.extrude(head, 0.0, 1.8 * h)]
    grasps = [_g(x0 + f * (x1 - x0), 0, h, Y, "across_handle") for f in (0.5, 0.3, 0.7, 0.4)]
    return ObjectModel(parts, grasps, long_axis=X, height_m=1.8 * h, radius_m=L / 2, info={"handle": True})


def goggles(p: dict, res: Res, rng: np.random.Generator) -> ObjectModel:
    """Goggles: two oval lenses joined by a narrow bridge, and a thin flat strap looping behind
    them. Grasps across each lens (its short axis); the bridge and the strap are no grasp."""
    a, b, h = p["lens_m"] / 2, p["lens_height_m"] / 2, p["height_m"]
    gap = p["bridge_m"]
    cx = a + gap / 2
    lenses = [M.extrude(M.ellipse(a, b, res(a)) + np.array([sx * cx, 0.0]), 0.0, h) for sx in (-1, 1)]
    bridge = np.array([[-cx + 0.6 * a, -0.2 * b], [cx - 0.6 * a, -0.2 * b], [cx - 0.6 * a, 0.25 * b],
                       [-cx + 0.6 * a, 0.25 * b]])
    band = p["strap_m"]
    strap = _strap(-cx - a + band / 2, cx + a - band / 2, -0.2 * b, p["strap_reach_m"], band, 24)
    parts = lenses + [M.extrude(bridge, 0.0, 0.7 * h), M.extrude(strap, 0.0, 0.003)]
    grasps = [_g(sx * cx, 0, h, Y, "across_lens") for sx in (-1, 1)]
    return ObjectModel(parts, grasps, long_axis=X, height_m=h, radius_m=cx + a + band,
                       info={"strap": True}, flat_parts=1)


def strap_camera(p: dict, res: Res, rng: np.random.Generator) -> ObjectModel:
    """Compact camera: a box body with a thin flat strap looping beside it. Grasps across the
    body's narrow width at its top (``info["top_face_outline"]``: the body's top face)."""
    L, W, H = p["length_m"], p["width_m"], p["height_m"]
    body = np.array([[-L / 2, -W / 2], [L / 2, -W / 2], [L / 2, W / 2], [-L / 2, W / 2]])
    band = p["strap_m"]
    strap = _strap(-0.35 * L, 0.35 * L, -W / 2 + band, p["strap_reach_m"], band, 24)
    parts = [M.extrude(body, 0.0, H), M.extrude(strap, 0.0, 0.003)]
    grasps = polygon_grasps(body, H)
    return ObjectModel(parts, grasps, long_axis=X, height_m=H, radius_m=math.hypot(L / 2, W / 2 + p["strap_reach_m"]),
                       info={"strap": True, "top_face_outline": M.ccw(body)}, flat_parts=1)


def clip(p: dict, res: Res, rng: np.random.Generator) -> ObjectModel:
    """Spring clip (clothes peg, bag clip) lying on its side, seen in profile: closed jaws (-x),
    a wider spring block, and two lever arms (+x) spreading apart with a V-shaped gap between
    them. Grasps across the closed jaws and across the spring block, closing along y; the levers
    are no grasp (they open the clip). Not convex: the gap between the levers."""
    L, w, h = p["length_m"], p["width_m"], p["height_m"]
    lever, spread, arm = p["lever_share"] * L, p["lever_gap_m"], 0.38 * w
    x0, x1 = -L / 2, L / 2
    xp = x1 - lever  # the pivot: jaws before it, levers after it
    spring = (0.12 * L, 1.35 * w)
    jaws = shapely.box(x0, -w / 2, xp, w / 2)
    block = shapely.box(xp - spring[0] / 2, -spring[1] / 2, xp + spring[0] / 2, spring[1] / 2)
    arms = [shapely.Polygon([(xp, s * (w / 2 - arm)), (x1, s * (spread / 2)), (x1, s * (spread / 2 + arm)),
                             (xp, s * w / 2)]) for s in (-1, 1)]
    outline = shapely.union_all([jaws, block, *arms]).simplify(1e-5)
    xy = M.ccw(np.asarray(outline.exterior.coords)[:-1])
    jaw_at = [_g(x0 + f * (xp - spring[0] / 2 - x0), 0, h / 2, Y, "across_jaws") for f in (0.5, 0.3, 0.7)]
    grasps = [jaw_at[0], _g(xp, 0, h / 2, Y, "across_spring"), *jaw_at[1:]]
    return ObjectModel([M.extrude(xy, 0.0, h)], grasps, long_axis=X, height_m=h,
                       radius_m=float(np.linalg.norm(xy, axis=1).max()), info={"outline": "clip"})


def _drop_short_edges(xy: np.ndarray, min_len: float) -> np.ndarray:
    """Merge vertices closer than ``min_len`` (keeps generated polygons free of slivers)."""
    keep = [xy[0]]
    for q in xy[1:]:
        if np.linalg.norm(q - keep[-1]) >= min_len:
            keep.append(q)
    if len(keep) > 3 and np.linalg.norm(keep[0] - keep[-1]) < min_len:
        keep.pop()
    return np.asarray(keep) if len(keep) >= 3 else xy


SHAPES: dict[str, Callable[[dict, Res, np.random.Generator], ObjectModel]] = {
    "box": box,
    "cylinder_lying": cylinder_lying,
    "cylinder_standing": cylinder_standing,
    "bottle": bottle,
    "sphere": sphere,
    "mug": mug,
    "ring": ring,
    "prism": prism,
    "l_shape": l_shape,
    "ellipse": ellipse,
    "stick": stick,
    "spoon": spoon,
    "convex_polygon": convex_polygon,
    "nonconvex_polygon": nonconvex_polygon,
    "rounded_rect": rounded_rect,
    "tall_box": tall_box,
    "hairbrush": hairbrush,
    "goggles": goggles,
    "strap_camera": strap_camera,
    "clip": clip,
}
