"""Triangle meshes as plain numpy arrays: extrusions of 2D outlines, spheres, tubes, torus arcs.

A :class:`Part` holds vertices ``V (n, 3)`` float64 (metres), triangles ``F (m, 3)`` int64 and
per-vertex shading normals ``N (n, 3)`` (unit; flat faces get their own vertices so edges stay
sharp, curved surfaces share smooth normals). ``convex`` says whether the part's image silhouette
is the convex hull of its projected vertices (true for convex bodies, and for a cup whose
interior is hidden behind its walls); otherwise the silhouette is the union of its triangles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Part:
    """One closed triangle mesh of an object (object frame, metres)."""

    V: np.ndarray
    F: np.ndarray
    N: np.ndarray
    convex: bool

    def transformed(self, T: np.ndarray) -> Part:
        """This part under the 4x4 rigid transform ``T``."""
        R, t = T[:3, :3], T[:3, 3]
        return Part(self.V @ R.T + t, self.F, self.N @ R.T, self.convex)


def merge(parts: list[Part]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Concatenate parts into one ``(V, F, N)`` mesh."""
    vs, fs, ns, off = [], [], [], 0
    for p in parts:
        vs.append(p.V)
        fs.append(p.F + off)
        ns.append(p.N)
        off += len(p.V)
    return np.concatenate(vs), np.concatenate(fs), np.concatenate(ns)


def polygon_area(xy: np.ndarray) -> float:
    """Signed area of a ``(n, 2)`` polygon (positive when counter-clockwise)."""
    x, y = xy[:, 0], xy[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def ccw(xy: np.ndarray) -> np.ndarray:
    """The polygon in counter-clockwise order."""
    xy = np.asarray(xy, dtype=np.float64)
    return xy if polygon_area(xy) > 0 else xy[::-1].copy()


def is_convex(xy: np.ndarray) -> bool:
    """Whether a simple polygon ``(n, 2)`` is convex."""
    d = np.roll(xy, -1, axis=0) - xy
    cross = d[:, 0] * np.roll(d[:, 1], -1) - d[:, 1] * np.roll(d[:, 0], -1)
    return bool(np.all(cross >= -1e-12) or np.all(cross <= 1e-12))


def ear_clip(xy: np.ndarray) -> np.ndarray:
    """Triangulate a simple counter-clockwise polygon by ear clipping.

    O(n^3) worst case in pure Python: meant for the small non-convex outlines used here
    (tens of vertices). Convex outlines should use a fan instead.

    Args:
        xy: ``(n, 2)`` counter-clockwise vertices, no repeated closing vertex.

    Returns:
        ``(n - 2, 3)`` int64 vertex indices, counter-clockwise triangles.
    """
    idx = list(range(len(xy)))
    tris: list[tuple[int, int, int]] = []

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    guard = 0
    while len(idx) > 3 and guard < 10 * len(xy) ** 2:
        guard += 1
        n = len(idx)
        for k in range(n):
            i0, i1, i2 = idx[(k - 1) % n], idx[k], idx[(k + 1) % n]
            a, b, c = xy[i0], xy[i1], xy[i2]
            if cross(a, b, c) <= 1e-14:
                continue  # reflex or degenerate vertex
            inside = False
            for j in idx:
                if j in (i0, i1, i2):
                    continue
                p = xy[j]
                if cross(a, b, p) >= 0 and cross(b, c, p) >= 0 and cross(c, a, p) >= 0:
                    inside = True
                    break
            if not inside:
                tris.append((i0, i1, i2))
                idx.pop(k)
                break
        else:
            raise ValueError("ear_clip: polygon is not simple or not counter-clockwise")
    tris.append((idx[0], idx[1], idx[2]))
    return np.asarray(tris, dtype=np.int64)


def triangulate(xy: np.ndarray) -> np.ndarray:
    """Cap triangulation of a counter-clockwise polygon: a fan when convex, else ear clipping."""
    n = len(xy)
    if is_convex(xy):
        return np.column_stack([np.zeros(n - 2, np.int64), np.arange(1, n - 1), np.arange(2, n)])
    return ear_clip(xy)


def extrude(outline_xy, z0: float, z1: float, smooth_deg: float = 30.0) -> Part:
    """A prism: the outline (counter-clockwise) between heights ``z0 < z1`` along z.

    Side-wall normals are smoothed across outline vertices that turn less than ``smooth_deg``
    (so tessellated curves shade smoothly) and kept sharp at real corners.
    """
    xy = ccw(outline_xy)
    n = len(xy)
    tri = triangulate(xy)
    top = np.column_stack([xy, np.full(n, z1)])
    bot = np.column_stack([xy, np.full(n, z0)])
    d = np.roll(xy, -1, axis=0) - xy  # edge i: vertex i -> i+1
    en = np.column_stack([d[:, 1], -d[:, 0]])
    en /= np.linalg.norm(en, axis=1, keepdims=True)  # outward normals of a CCW outline
    prev = np.roll(en, 1, axis=0)  # normal of the edge ending at vertex i
    turn = np.degrees(np.arccos(np.clip(np.sum(prev * en, axis=1), -1, 1)))
    smooth = turn < smooth_deg
    avg = prev + en
    avg /= np.maximum(np.linalg.norm(avg, axis=1, keepdims=True), 1e-12)
    # normals at the start (vertex i) and end (vertex i+1) of side quad i
    n_start = np.where(smooth[:, None], avg, en)
    nxt = np.roll(np.arange(n), -1)
    n_end = np.where(smooth[nxt][:, None], avg[nxt], en)
    sv = np.concatenate([bot, bot[nxt], top[nxt], top])  # 4n: quad i uses i, n+i, 2n+i, 3n+i
    sn2 = np.concatenate([n_start, n_end, n_end, n_start])
    sn = np.column_stack([sn2, np.zeros(4 * n)])
    i = np.arange(n)
    side_f = np.concatenate([np.column_stack([i, n + i, 2 * n + i]), np.column_stack([i, 2 * n + i, 3 * n + i])])
    V = np.concatenate([top, bot, sv])
    N = np.concatenate([np.tile([0.0, 0.0, 1.0], (n, 1)), np.tile([0.0, 0.0, -1.0], (n, 1)), sn])
    F = np.concatenate([tri, tri[:, ::-1] + n, side_f + 2 * n])
    return Part(V, F, N, convex=is_convex(xy))


def circle(radius: float, n: int, center=(0.0, 0.0), phase: float = 0.0) -> np.ndarray:
    """``(n, 2)`` counter-clockwise circle vertices."""
    a = phase + 2 * math.pi * np.arange(n) / n
    return np.column_stack([center[0] + radius * np.cos(a), center[1] + radius * np.sin(a)])


def ellipse(a: float, b: float, n: int) -> np.ndarray:
    """``(n, 2)`` counter-clockwise ellipse vertices, semi-axes ``a`` (x) and ``b`` (y)."""
    t = 2 * math.pi * np.arange(n) / n
    return np.column_stack([a * np.cos(t), b * np.sin(t)])


def rounded_rect(length: float, width: float, r: float, n_arc: int) -> np.ndarray:
    """Counter-clockwise rounded rectangle centred at 0, ``n_arc`` vertices per corner arc."""
    hx, hy = length / 2 - r, width / 2 - r
    pts = []
    for (cx, cy), a0 in (((hx, -hy), -math.pi / 2), ((hx, hy), 0.0), ((-hx, hy), math.pi / 2),
                         ((-hx, -hy), math.pi)):
        a = a0 + (math.pi / 2) * np.arange(n_arc + 1) / n_arc
        pts.append(np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a)]))
    return np.concatenate(pts)


def sphere(radius: float, n_lon: int, n_lat: int, center=(0.0, 0.0, 0.0)) -> Part:
    """UV sphere with smooth normals."""
    lat = np.linspace(0, math.pi, n_lat + 1)[1:-1]
    lon = 2 * math.pi * np.arange(n_lon) / n_lon
    la, lo = np.meshgrid(lat, lon, indexing="ij")
    ring = np.stack([np.sin(la) * np.cos(lo), np.sin(la) * np.sin(lo), np.cos(la)], -1).reshape(-1, 3)
    unit = np.concatenate([[[0, 0, 1.0]], ring, [[0, 0, -1.0]]])
    n_r = len(lat)
    faces = []
    j = np.arange(n_lon)
    j1 = (j + 1) % n_lon
    faces.append(np.column_stack([np.zeros(n_lon, np.int64), 1 + j, 1 + j1]))
    for r in range(n_r - 1):
        a, b = 1 + r * n_lon + j, 1 + r * n_lon + j1
        c, d = 1 + (r + 1) * n_lon + j, 1 + (r + 1) * n_lon + j1
        faces += [np.column_stack([a, c, d]), np.column_stack([a, d, b])]
    last = len(unit) - 1
    base = 1 + (n_r - 1) * n_lon
    faces.append(np.column_stack([np.full(n_lon, last), base + j1, base + j]))
    return Part(unit * radius + np.asarray(center), np.concatenate(faces).astype(np.int64), unit, convex=True)


def tube(r_out: float, r_in: float, height: float, n: int) -> Part:
    """A hollow cylinder (roll of tape) standing on z=0: outer and inner walls, annular caps."""
    ang = 2 * math.pi * np.arange(n) / n
    c, s = np.cos(ang), np.sin(ang)
    j = np.arange(n)
    j1 = (j + 1) % n
    verts, norms, faces, off = [], [], [], 0

    def add(v, nn, f):
        nonlocal off
        verts.append(v)
        norms.append(nn)
        faces.append(f + off)
        off += len(v)

    for r, sign in ((r_out, 1.0), (r_in, -1.0)):  # walls: bottom ring j, top ring n + j
        v = np.concatenate([np.column_stack([r * c, r * s, np.zeros(n)]), np.column_stack([r * c, r * s, np.full(n, height)])])
        nn = np.tile(np.column_stack([sign * c, sign * s, np.zeros(n)]), (2, 1))
        add(v, nn, np.concatenate([np.column_stack([j, j1, n + j1]), np.column_stack([j, n + j1, n + j])]))
    for z, nz in ((height, 1.0), (0.0, -1.0)):  # caps: outer ring j, inner ring n + j
        v = np.concatenate([np.column_stack([r_out * c, r_out * s, np.full(n, z)]), np.column_stack([r_in * c, r_in * s, np.full(n, z)])])
        nn = np.tile([0.0, 0.0, nz], (2 * n, 1))
        add(v, nn, np.concatenate([np.column_stack([j, j1, n + j1]), np.column_stack([j, n + j1, n + j])]))
    return Part(np.concatenate(verts), np.concatenate(faces).astype(np.int64), np.concatenate(norms), convex=False)


def torus_arc(center, e1, e2, major: float, minor: float, theta0: float, theta1: float,
              n_major: int, n_minor: int) -> Part:
    """Part of a torus (a mug handle): the tube of radius ``minor`` around the arc
    ``center + major (cos t e1 + sin t e2)`` for ``t`` in ``[theta0, theta1]``, open-ended."""
    e1, e2 = np.asarray(e1, float), np.asarray(e2, float)
    e3 = np.cross(e1, e2)
    t = np.linspace(theta0, theta1, n_major + 1)
    p = 2 * math.pi * np.arange(n_minor) / n_minor
    T, P = np.meshgrid(t, p, indexing="ij")
    radial = np.cos(T)[..., None] * e1 + np.sin(T)[..., None] * e2
    normal = np.cos(P)[..., None] * radial + np.sin(P)[..., None] * e3
    V = np.asarray(center, float) + major * radial + minor * normal
    i = np.arange(n_major)[:, None]
    k = np.arange(n_minor)[None, :]
    k1 = (k + 1) % n_minor
    a, b = i * n_minor + k, i * n_minor + k1
    c, d = (i + 1) * n_minor + k, (i + 1) * n_minor + k1
    F = np.concatenate([np.stack([a, c, d], -1).reshape(-1, 3), np.stack([a, d, b], -1).reshape(-1, 3)])
    return Part(V.reshape(-1, 3), F.astype(np.int64), normal.reshape(-1, 3), convex=False)


def segments_for(radius_m: float, px_per_m: float, chord_px: float, lo: int = 24, hi: int = 256) -> int:
    """Vertices on a circle of ``radius_m`` so that its image chords are about ``chord_px``."""
    n = int(math.ceil(2 * math.pi * radius_m * px_per_m / max(chord_px, 0.5)))
    return int(min(max(n, lo), hi))
