"""Exact image-space truth: the object's silhouette polygon, its straight edges and corners, and
ground-truth grasp rectangles derived from the shape's grasp candidates.

The silhouette is the union of the projected mesh (convex hull of the projected vertices for
parts flagged ``convex``, union of projected triangles otherwise), so it agrees with the ray-cast
mask up to pixel sampling. Edges and corners are read off that polygon:

* an **edge** is a straight outline piece (polygon sides turning less than 0.5 degrees from one
  to the next merged) at least ``min_edge_px`` long; curved surfaces are tessellated finely
  enough (``chord_px``, at least 24 segments a circle, so 15 degrees a vertex) that their facets
  are neither edges nor corners;
* a **sharp corner** is an outline vertex turning at least ``sharp_corner_deg``; sharp vertices
  joined by sides shorter than ``corner_merge_px`` (a bevel) are one corner, placed where the
  sides entering and leaving the run meet;
* a **curved corner** is a smooth bend between two consecutive edges whose total turn lies in
  ``[sharp_corner_deg, curved_corner_max_deg]`` (a rounded rectangle's corner; a cylinder's
  round end turns ~180 degrees and is no corner). It sits at the bend's arc-length middle.

:func:`nearly_straight` lists the stretches that are straight only to within half a pixel (a mug
handle's side): evaluations count an edge predicted there as neither hit nor false alarm.
"""

from __future__ import annotations

import math

import numpy as np
import shapely

from toolkit.geometry import Grasp2D, line_intersection
from toolkit.synth.render import Camera
from toolkit.synth.shapes import GraspCandidate, ObjectModel


def silhouette(parts_world, camera: Camera):
    """Union of the projected parts: a shapely Polygon (or MultiPolygon) in pixels."""
    polys = []
    for part in parts_world:
        uv = camera.project(part.V)
        if part.convex:
            polys.append(shapely.convex_hull(shapely.multipoints(uv)))
            continue
        tri = uv[part.F]
        cross = (tri[:, 1, 0] - tri[:, 0, 0]) * (tri[:, 2, 1] - tri[:, 0, 1]) - \
                (tri[:, 1, 1] - tri[:, 0, 1]) * (tri[:, 2, 0] - tri[:, 0, 0])
        tri = tri[np.abs(cross) > 1e-6]
        polys.extend(shapely.polygons(tri))
    out = shapely.union_all(polys)
    return _clean(out)


def top_face_truth(outline_xy: np.ndarray, z_m: float, T_wo: np.ndarray, camera: Camera):
    """The projected top face of an extruded object: the polygon and its raster.

    Args:
        outline_xy: ``(K, 2)`` the face's outline in the object frame, at height ``z_m``.
        T_wo: ``(4, 4)`` object to world.
        camera: the scene's camera.

    Returns:
        ``(shapely Polygon in pixels, (H, W) bool mask)``: the chords and the jaw clearance of a
        top-down grasp are measured on this face, not on the whole silhouette.
    """
    pts = np.column_stack([outline_xy, np.full(len(outline_xy), float(z_m))])
    world = pts @ T_wo[:3, :3].T + T_wo[:3, 3]
    poly = shapely.Polygon(camera.project(world)).buffer(0)
    return poly, polygon_mask(poly, (camera.height, camera.width))


def polygon_mask(geom, hw: tuple[int, int]) -> np.ndarray:
    """``(H, W)`` bool raster of a shapely Polygon or MultiPolygon in pixels (holes cleared)."""
    import cv2

    out = np.zeros(hw, bool)
    for g in getattr(geom, "geoms", [geom]):  # each polygon on its own (an island in a hole stays)
        if g.is_empty:
            continue
        one = np.zeros(hw, np.uint8)
        cv2.fillPoly(one, [np.round(np.asarray(g.exterior.coords) * 16).astype(np.int32)], 1, shift=4)
        for hole in g.interiors:
            cv2.fillPoly(one, [np.round(np.asarray(hole.coords) * 16).astype(np.int32)], 0, shift=4)
        out |= one.astype(bool)
    return out


def _clean(geom, min_hole_px2: float = 2.0):
    """Drop numerical slivers: tiny holes and tiny pieces; remove duplicate vertices."""
    pieces = [g for g in getattr(geom, "geoms", [geom]) if g.area > 1.0]
    fixed = []
    for g in pieces:
        holes = [h for h in g.interiors if shapely.Polygon(h).area >= min_hole_px2]
        fixed.append(shapely.Polygon(g.exterior, holes))
    out = fixed[0] if len(fixed) == 1 else shapely.MultiPolygon(fixed)
    return shapely.simplify(out, 0.01)


def _ring_features(xy: np.ndarray, solid_sign: float, cfg) -> tuple[list[dict], list[dict]]:
    """Edges and corners of one closed ring ``(n, 2)`` (no repeated end point)."""
    # merge collinear sides (union/simplify leave vertices on straight runs)
    for _ in range(3):
        d_in = xy - np.roll(xy, 1, axis=0)
        d_out = np.roll(xy, -1, axis=0) - xy
        turn = np.arctan2(d_in[:, 0] * d_out[:, 1] - d_in[:, 1] * d_out[:, 0], np.sum(d_in * d_out, axis=1))
        keep = (np.abs(np.degrees(turn)) >= 0.5) & (np.linalg.norm(d_out, axis=1) > 1e-6)
        if keep.all() or keep.sum() < 3:
            break
        xy = xy[keep]
    n = len(xy)
    d_in = xy - np.roll(xy, 1, axis=0)
    d_out = np.roll(xy, -1, axis=0) - xy
    turn = np.degrees(np.arctan2(d_in[:, 0] * d_out[:, 1] - d_in[:, 1] * d_out[:, 0], np.sum(d_in * d_out, axis=1)))
    seg_len = np.linalg.norm(d_out, axis=1)  # segment k: vertex k -> k+1
    straight = np.flatnonzero(seg_len >= cfg.min_edge_px)
    edges = [{"p0": xy[k].tolist(), "p1": xy[(k + 1) % n].tolist(), "length_px": float(seg_len[k])}
             for k in straight]
    sharp = np.abs(turn) >= cfg.sharp_corner_deg
    corners = [_sharp_corner(xy, turn, group, solid_sign) for group in _sharp_groups(sharp, seg_len, cfg.corner_merge_px)]
    for a, b in zip(straight, np.roll(straight, -1)):
        if len(straight) < 2 and a == b:
            break
        chain = [(a + 1 + i) % n for i in range(((b - a) % n) or n)]  # vertices a+1 .. b
        if len(chain) < 2 or sharp[chain].any():
            continue
        total = float(np.sum(turn[chain]))
        if not (cfg.sharp_corner_deg <= abs(total) <= cfg.curved_corner_max_deg):
            continue
        pts = xy[chain]
        cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        k = int(np.argmin(np.abs(cum - cum[-1] / 2)))
        corners.append({"x": float(pts[k, 0]), "y": float(pts[k, 1]), "curved": True, "turn_deg": total,
                        "convex": bool(total * solid_sign > 0)})
    return edges, corners


def _sharp_groups(sharp: np.ndarray, seg_len: np.ndarray, merge_px: float) -> list[list[int]]:
    """Runs of sharp vertices joined by sides shorter than ``merge_px`` (a bevel: the short
    vertical edge of a prism seen obliquely splits one corner into two vertices a few pixels
    apart). ``sharp``: ``(n,)`` bool per vertex; ``seg_len``: ``(n,)`` length of side k -> k+1."""
    n = len(sharp)
    idx = np.flatnonzero(sharp)
    if len(idx) == 0:
        return []

    def joined(k: int) -> bool:  # vertex k and k + 1 are one corner
        return bool(sharp[k] and sharp[(k + 1) % n] and seg_len[k] < merge_px)

    starts = [int(k) for k in idx if not joined((k - 1) % n)]
    if not starts:  # every sharp vertex chained to the next: one tiny polygon, one corner
        return [[int(k) for k in idx]]
    groups = []
    for k in starts:
        g = [k]
        while joined(g[-1]) and len(g) < n:
            g.append((g[-1] + 1) % n)
        groups.append(g)
    return groups


def _sharp_corner(xy: np.ndarray, turn: np.ndarray, group: list[int], solid_sign: float) -> dict:
    """One sharp corner from a run of vertices: where the side entering the run's first vertex
    meets the side leaving its last one (the run's turn-weighted mean if that point is off)."""
    n = len(xy)
    pts = xy[group]
    w = np.abs(turn[group])
    centre = (pts * w[:, None]).sum(axis=0) / w.sum()
    if len(group) > 1:
        a0, a1 = xy[(group[0] - 1) % n], xy[group[0]]
        b0, b1 = xy[group[-1]], xy[(group[-1] + 1) % n]
        u, v = a1 - a0, b1 - b0
        meet = line_intersection(a0, u / np.linalg.norm(u), b0, v / np.linalg.norm(v))
        if meet is not None and np.hypot(*(meet - centre)) <= np.hypot(*(pts[-1] - pts[0])):
            centre = meet
    total = float(np.sum(turn[group]))
    return {"x": float(centre[0]), "y": float(centre[1]), "curved": False, "turn_deg": total,
            "convex": bool(total * solid_sign > 0)}


def outline_features(poly, cfg) -> tuple[list[dict], list[dict]]:
    """Straight edges and corners of a silhouette polygon.

    Args:
        poly: shapely Polygon/MultiPolygon in pixels.
        cfg: :class:`toolkit.synth.config.TruthConfig`.

    Returns:
        ``edges``: ``[{"p0": [x, y], "p1": [x, y], "length_px"}]``;
        ``corners``: ``[{"x", "y", "curved", "turn_deg", "convex"}]`` (``convex`` relative to the
        object region).
    """
    edges, corners = [], []
    for g in getattr(poly, "geoms", [poly]):
        g = shapely.orient_polygons(g)  # exterior counter-clockwise (in x-right/y-down numbers)
        rings = [(g.exterior, 1.0)] + [(h, 1.0) for h in g.interiors]
        for ring, sign in rings:
            xy = np.asarray(ring.coords)[:-1]
            e, c = _ring_features(xy, sign, cfg)
            edges += e
            corners += c
    return edges, _merge_close(corners, cfg.corner_merge_px)


def nearly_straight(silhouette: dict, min_len_px: float, tol_px: float = 0.5) -> np.ndarray:
    """Outline stretches that are straight to within ``tol_px`` but need not be exactly straight.

    The exact truth calls a stretch an edge only when the polygon is straight (a mug handle's
    side bowing 0.2 px over 20 px is not). At pixel resolution such a stretch cannot be told
    from a straight one, so an evaluation treats an edge predicted on it as *difficult* (neither
    hit nor false alarm, like PASCAL VOC's difficult objects). Found by Ramer-Douglas-Peucker
    with ``tol_px`` on every ring: the sides of at least ``min_len_px``.

    Args:
        silhouette: ``synth.json``'s ``{"exterior": [[x, y], ...], "holes": [[[x, y], ...], ...]}``.

    Returns:
        ``(K, 2, 2)`` segment endpoints in pixels.
    """
    out = []
    for ring in [silhouette["exterior"], *silhouette.get("holes", [])]:
        xy = np.asarray(ring, float)
        if len(xy) < 3:
            continue
        simple = np.asarray(shapely.simplify(shapely.LinearRing(xy), tol_px).coords)
        for a, b in zip(simple[:-1], simple[1:]):
            if np.hypot(*(b - a)) >= min_len_px:
                out.append((a, b))
    return np.asarray(out, float).reshape(-1, 2, 2)


def _merge_close(corners: list[dict], radius_px: float) -> list[dict]:
    """One corner per cluster: two sharp turns a pixel apart (a bevel the union left) are one
    corner, placed at their mean with their summed turn."""
    out: list[dict] = []
    for c in corners:
        for o in out:
            if math.hypot(c["x"] - o["x"], c["y"] - o["y"]) <= radius_px and c["curved"] == o["curved"]:
                o["x"], o["y"] = (o["x"] + c["x"]) / 2, (o["y"] + c["y"]) / 2
                o["turn_deg"] += c["turn_deg"]
                o["convex"] = bool(o["turn_deg"] > 0)
                break
        else:
            out.append(dict(c))
    return out


# --------------------------------------------------------------------------------------------
# grasps


def _chord(poly, c, u, snap_px: float = 3.0):
    """The piece of the image line ``c + s u`` inside ``poly`` through (or within ``snap_px`` of) ``c``."""
    c, u = np.asarray(c, float), np.asarray(u, float)
    line = shapely.LineString([c - 3000 * u, c + 3000 * u])
    inter = poly.intersection(line)
    best, best_d = None, snap_px
    pt = shapely.Point(c)
    for piece in getattr(inter, "geoms", [inter]):
        if piece.geom_type != "LineString" or piece.is_empty:
            continue
        dist = piece.distance(pt)
        if dist <= best_d:
            best, best_d = np.asarray(piece.coords), dist
    if best is None:
        return None
    return best[0], best[-1]


def on_mask(mask: np.ndarray, pts) -> np.ndarray:
    """``(N,)`` bool: the pixel containing each ``(x, y)`` point is object (outside the image: False)."""
    pts = np.asarray(pts, float).reshape(-1, 2)
    col, row = np.floor(pts[:, 0]).astype(int), np.floor(pts[:, 1]).astype(int)
    h, w = mask.shape
    inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
    out = np.zeros(len(pts), bool)
    out[inside] = mask[row[inside], col[inside]]
    return out


def in_image(mask: np.ndarray, pts, margin: float = 1.0) -> bool:
    pts = np.asarray(pts, float).reshape(-1, 2)
    h, w = mask.shape
    return bool(np.all((pts[:, 0] >= margin) & (pts[:, 0] <= w - margin) & (pts[:, 1] >= margin) & (pts[:, 1] <= h - margin)))


def jaw_points(g: Grasp2D, n: int = 5) -> np.ndarray:
    """``(2 n, 2)`` samples along both jaw edges (the rectangle's short sides p1p2 and p3p0)."""
    c = g.corners()
    t = np.linspace(0, 1, n)[:, None]
    return np.concatenate([c[1] + t * (c[2] - c[1]), c[3] + t * (c[0] - c[3])])


def jaw_ends(g: Grasp2D) -> np.ndarray:
    """``(2, 2)`` midpoints of the jaw edges: the contacts at +-width/2."""
    return g.contacts()


def _image_axis(cand: GraspCandidate, T_wo: np.ndarray, camera: Camera):
    """Projected centre ``(2,)``, unit image direction ``(2,)`` and camera depth (m) of a candidate."""
    p = T_wo[:3, :3] @ np.asarray(cand.point_m) + T_wo[:3, 3]
    u = T_wo[:3, :3] @ np.asarray(cand.dir)
    uv = camera.project(np.stack([p, p + 0.01 * u]))
    d = uv[1] - uv[0]
    z = float(camera.to_camera(p[None])[0, 2])
    return uv[0], d / max(np.linalg.norm(d), 1e-12), z


def _record(g: Grasp2D, kind: str) -> dict:
    return {"x": g.x, "y": g.y, "angle_rad": g.angle_rad, "width": g.width, "height": g.height, "kind": kind}


def grasp_truth(model: ObjectModel, T_wo: np.ndarray, camera: Camera, poly, mask: np.ndarray,
                cfg, rng: np.random.Generator) -> tuple[list[dict], list[dict]]:
    """Positive and negative rectangles for one scene.

    Positives: for each candidate, the silhouette chord along its closing direction through its
    projected centre; centre = chord middle; opening = chord + a margin per side
    (``margin_frac`` of the chord, at least ``margin_min_px``), capped at the gripper's stroke in
    pixels at that depth; jaw size = ``jaw_ratio`` x opening, at least ``jaw_min_m`` at that
    depth (Cornell's jaws are about the gripper's size). Kept only when the centre is on the
    mask and both jaw edges are off it and inside the image. Variants
    (turned by up to ``variant_angle_deg``, slid along the jaw, re-fitted to the silhouette and
    checked the same way) fill up to a per-scene count drawn from ``positives_per_scene``.

    Negatives (kinds): ``handle`` (across a mug's handle), ``too_wide`` (the object is wider than
    the stroke along that line), ``rotated``/``along_long_axis`` (a positive turned 90 degrees so a
    jaw lands on the object), ``too_narrow`` (symmetric objects: opening smaller than the object),
    ``off_object`` (a positive moved beside the object, centre on the table).

    Args:
        cfg: :class:`toolkit.synth.config.GraspConfig`.

    Returns:
        ``(positives, negatives)``: lists of ``{"x", "y", "angle_rad", "width", "height", "kind"}``.
    """
    fx = float(camera.K[0, 0])
    n_wanted = int(rng.integers(cfg.positives_per_scene[0], cfg.positives_per_scene[1] + 1))
    positives: list[tuple[Grasp2D, str]] = []
    too_wide: list[Grasp2D] = []

    def rect_on_line(c, u, z: float):
        """(positive or None, too-wide rectangle or None) on the image line ``c + s u``."""
        chord = _chord(poly, c, u)
        if chord is None:
            return None, None
        a, b = chord
        length = float(np.linalg.norm(b - a))
        m = 0.5 * (a + b)
        max_px = cfg.max_opening_m * fx / z
        margin = max(cfg.margin_min_px, length * float(rng.uniform(*cfg.margin_frac)))
        opening = length + 2 * margin
        angle = math.atan2(u[1], u[0])
        jaw = opening * float(rng.uniform(*cfg.jaw_ratio))
        if length + 2 * cfg.margin_min_px > max_px:  # wider than the stroke: a gripper-sized jaw
            return None, Grasp2D(m[0], m[1], angle, opening, max_px * float(rng.uniform(*cfg.jaw_ratio)))
        opening = min(opening, max_px)
        jaw = max(min(jaw, opening * cfg.jaw_ratio[1]), cfg.jaw_min_m * fx / z)
        return Grasp2D(m[0], m[1], angle, opening, jaw), None

    def rect_across(cand: GraspCandidate):
        c, u, z = _image_axis(cand, T_wo, camera)
        g, wide = rect_on_line(c, u, z)
        return g, wide, z

    def valid(g: Grasp2D) -> bool:
        return bool(on_mask(mask, [g.center])[0] and in_image(mask, g.corners())
                    and not on_mask(mask, jaw_points(g)).any())

    depth: list[float] = []
    for cand in model.grasps:
        g, wide, z = rect_across(cand)
        if wide is not None:
            too_wide.append(wide)
        if g is not None and len(positives) < n_wanted and valid(g):
            positives.append((g, cand.kind))
            depth.append(z)
    if not positives:  # every candidate failed in the image (a star's spikes): search directions
        c0, _, z0 = _image_axis(GraspCandidate((0.0, 0.0, 0.5 * model.height_m), (1.0, 0.0, 0.0), "search"),
                                T_wo, camera)
        found = []
        for a in np.arange(18) * math.pi / 18:
            g, _ = rect_on_line(c0, np.array([math.cos(a), math.sin(a)]), z0)
            if g is not None and valid(g):
                found.append(g)
        for g in sorted(found, key=lambda g: g.width)[:2]:
            positives.append((g, "searched"))
            depth.append(z0)
    # variants (turned a little, slid along the jaw) fill up to n_wanted, like the several
    # slightly different rectangles a Cornell labeller draws per grasp
    base = list(zip(positives, depth))
    for t in range(4 * n_wanted):
        if not base or len(positives) >= n_wanted:
            break
        (p, kind), z = base[t % len(base)]
        a = p.angle_rad + math.radians(float(rng.uniform(-1, 1)) * cfg.variant_angle_deg)
        v = np.array([-math.sin(p.angle_rad), math.cos(p.angle_rad)])
        c = np.array(p.center) + v * float(rng.uniform(-0.3, 0.3)) * p.height
        g, _ = rect_on_line(c, np.array([math.cos(a), math.sin(a)]), z)
        if g is None or not valid(g):
            continue
        if any(math.hypot(g.x - q.x, g.y - q.y) < 3 and abs(math.remainder(g.angle_rad - q.angle_rad, math.pi)) < 0.05
               for q, _ in positives):
            continue
        positives.append((g, kind))

    negatives: list[tuple[Grasp2D, str]] = []
    if model.handle is not None:
        g, _, _ = rect_across(model.handle)
        if g is not None and in_image(mask, g.corners()):
            negatives.append((g, "handle"))
    if model.long_axis is not None:
        _, wide, _ = rect_across(GraspCandidate((0.0, 0.0, 0.5 * model.height_m), model.long_axis, "long"))
        if wide is not None:
            too_wide.insert(0, wide)
    for g in too_wide[:1]:
        if in_image(mask, g.corners()):
            negatives.append((g, "too_wide"))
    long_img = None
    if model.long_axis is not None:
        _, long_img, _ = _image_axis(GraspCandidate((0.0, 0.0, 0.0), model.long_axis, "long"), T_wo, camera)
    for k, (p, _) in enumerate(positives[:2]):
        tries = []
        if not model.symmetric:
            q = Grasp2D(p.x, p.y, p.angle_rad + math.pi / 2, p.width, p.height)
            along = long_img is not None and abs(math.cos(q.angle_rad) * long_img[0]
                                                 + math.sin(q.angle_rad) * long_img[1]) > 0.94
            tries.append((q, "along_long_axis" if along else "rotated"))
        tries.append((Grasp2D(p.x, p.y, p.angle_rad, 0.55 * (p.width - 2 * cfg.margin_min_px), p.height), "too_narrow"))
        for q, kind in tries:  # the first that really puts a jaw on the object
            if on_mask(mask, jaw_ends(q)).any() and in_image(mask, q.corners()):
                negatives.append((q, kind))
                break
        if k == 0:
            off = _off_object(p, poly, mask, rng)
            if off is not None:
                negatives.append((off, "off_object"))
    negatives = negatives[: cfg.max_negatives]
    return [_record(g, k) for g, k in positives], [_record(g, k) for g, k in negatives]


def _off_object(p: Grasp2D, poly, mask: np.ndarray, rng: np.random.Generator) -> Grasp2D | None:
    """``p`` slid along its jaw direction until its centre is clear of the object."""
    v = np.array([-math.sin(p.angle_rad), math.cos(p.angle_rad)])
    sign = 1.0 if rng.random() < 0.5 else -1.0
    for s in (sign, -sign):
        for step in range(8, 400, 6):
            c = np.array([p.x, p.y]) + s * step * v
            q = Grasp2D(c[0], c[1], p.angle_rad, p.width, p.height)
            if poly.distance(shapely.Point(c)) >= 0.5 * p.height + 6:
                if in_image(mask, q.corners()) and not on_mask(mask, [q.center])[0]:
                    return q
                break
    return None
