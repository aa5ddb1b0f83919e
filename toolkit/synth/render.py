"""Camera, table scene and CPU ray casting (Open3D ``RaycastingScene``), shading and sensor noise.

World frame: metres, z up, the table top is the plane ``z = 0``; the camera looks down at the
world origin. Camera frame: x right, y down, z forward (the toolkit's 3D convention). The ray of
pixel ``(col, row)`` goes through the pixel centre ``(col + 0.5, row + 0.5)``, so a camera-frame
point projects with ``toolkit.geometry.project_points(p, K)`` into its own pixel.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np

from toolkit.synth import meshes as M

NONE, FLOOR, TABLE, OBJECT = 0, 1, 2, 3


@dataclass(frozen=True)
class Camera:
    """Pinhole camera: intrinsics ``K`` (3, 3), world-to-camera rotation ``R`` (3, 3), centre ``C`` (3,) m."""

    K: np.ndarray
    R: np.ndarray
    C: np.ndarray
    width: int = 640
    height: int = 480

    @classmethod
    def looking_at(cls, K, target, distance_m: float, tilt_rad: float, azimuth_rad: float,
                   roll_rad: float, width: int = 640, height: int = 480) -> Camera:
        """A camera ``distance_m`` from ``target``, its axis ``tilt_rad`` off straight down.

        Image right is about world +x and image down about world -y (turned by ``roll_rad``).
        """
        target = np.asarray(target, dtype=float)
        up = np.array([math.sin(tilt_rad) * math.cos(azimuth_rad), math.sin(tilt_rad) * math.sin(azimuth_rad),
                       math.cos(tilt_rad)])
        C = target + distance_m * up
        f = -up
        y_hint = np.array([math.sin(roll_rad), -math.cos(roll_rad), 0.0])
        x = np.cross(y_hint, f)
        x /= np.linalg.norm(x)
        y = np.cross(f, x)
        return cls(np.asarray(K, float), np.stack([x, y, f]), C, width, height)

    def world_to_camera(self) -> np.ndarray:
        """4x4 extrinsic matrix ``p_cam = T @ p_world``."""
        T = np.eye(4)
        T[:3, :3] = self.R
        T[:3, 3] = -self.R @ self.C
        return T

    def camera_to_world(self) -> np.ndarray:
        """4x4 camera pose in the world."""
        T = np.eye(4)
        T[:3, :3] = self.R.T
        T[:3, 3] = self.C
        return T

    def to_camera(self, pts_w) -> np.ndarray:
        """``(N, 3)`` world points -> camera frame."""
        return (np.asarray(pts_w, float) - self.C) @ self.R.T

    def project(self, pts_w) -> np.ndarray:
        """``(N, 3)`` world points -> ``(N, 2)`` pixel coordinates."""
        from toolkit.geometry import project_points

        return project_points(self.to_camera(pts_w), self.K)

    def ray_dirs_camera(self) -> np.ndarray:
        """``(H, W, 3)`` float64 camera-frame ray directions ``K^-1 [col + .5, row + .5, 1]`` (z = 1).

        Cached per intrinsics (read-only array)."""
        return _ray_dirs(tuple(self.K.ravel().tolist()), self.width, self.height)


@functools.lru_cache(maxsize=8)
def _ray_dirs(K: tuple, width: int, height: int) -> np.ndarray:
    fx, _, cx, _, fy, cy = K[:6]
    d = np.empty((height, width, 3))
    d[..., 0] = ((np.arange(width) + 0.5 - cx) / fx)[None, :]
    d[..., 1] = ((np.arange(height) + 0.5 - cy) / fy)[:, None]
    d[..., 2] = 1.0
    d.setflags(write=False)
    return d


def world_rays(camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    """``(H*W, 3)`` float32 world ray directions (camera z = 1) and their unit versions (cached)."""
    return _world_rays(tuple(camera.K.ravel().tolist()), tuple(camera.R.ravel().tolist()), camera.width, camera.height)


@functools.lru_cache(maxsize=4)
def _world_rays(K: tuple, Rt: tuple, width: int, height: int):
    d = _ray_dirs(K, width, height).reshape(-1, 3)
    R = np.asarray(Rt).reshape(3, 3)
    # d @ R written out: numpy's matmul would go through a multi-threaded BLAS
    w = (d[:, 0:1] * R[0] + d[:, 1:2] * R[1] + d[:, 2:3] * R[2]).astype(np.float32)
    unit = w / np.sqrt(np.einsum("kc,kc->k", w, w))[:, None]
    w.setflags(write=False)
    unit.setflags(write=False)
    return w, unit


CAST_THREADS = 0  # Open3D ray-casting threads (0 = all); worker processes set 1


@functools.lru_cache(maxsize=8)
def _radial2(width: int, height: int) -> np.ndarray:
    """``(H, W)`` float32 squared distance from the image centre, 1 at the corners."""
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32)
    r = ((xx - width / 2) ** 2 + (yy - height / 2) ** 2) / ((width / 2) ** 2 + (height / 2) ** 2)
    r.setflags(write=False)
    return r


@dataclass(frozen=True)
class Session:
    """What scenes of one background share: camera, table board, floor, light."""

    number: int
    camera: Camera
    table_center_m: tuple[float, float]
    table_size_m: tuple[float, float]
    thickness_m: float
    table_rgb: tuple[float, float, float]
    floor_rgb: tuple[float, float, float]
    light_dir: tuple[float, float, float]
    texture_seed: int
    light_rgb: tuple[float, float, float] = (1.0, 1.0, 1.0)  # exposure x the light's colour, per channel


@dataclass
class View:
    """One rendered view: shaded linear image and the geometry behind every pixel.

    Attributes:
        shade: ``(H, W, 3)`` float32 colour in [0, 1] before blur/noise.
        z_m: ``(H, W)`` camera-frame depth (inf where nothing was hit).
        kind: ``(H, W)`` uint8 NONE / FLOOR / TABLE / OBJECT.
    """

    shade: np.ndarray
    z_m: np.ndarray
    kind: np.ndarray


def table_meshes(s: Session) -> list[tuple[np.ndarray, np.ndarray]]:
    """Floor quad and table board as ``(V, F)`` world meshes."""
    cx, cy = s.table_center_m
    sx, sy = s.table_size_m
    board = M.extrude(np.array([[-sx / 2, -sy / 2], [sx / 2, -sy / 2], [sx / 2, sy / 2], [-sx / 2, sy / 2]]),
                      -s.thickness_m, 0.0)
    V = board.V + np.array([cx, cy, 0.0])
    e = 4.0
    floor_v = np.array([[-e, -e, -s.thickness_m], [e, -e, -s.thickness_m], [e, e, -s.thickness_m], [-e, e, -s.thickness_m]])
    floor_f = np.array([[0, 1, 2], [0, 2, 3]])
    return [(floor_v, floor_f), (V, board.F)]


def _texture(seed: int, h: int, w: int, cells: tuple[int, int]) -> np.ndarray:
    """Smooth blotchy noise ``(h, w)`` with zero mean and unit-ish amplitude."""
    rng = np.random.default_rng(seed)
    small = rng.normal(0.0, 1.0, cells).astype(np.float32)
    return cv2.resize(small, (w, h), interpolation=cv2.INTER_CUBIC)


def cast(camera: Camera, meshes: list[tuple[np.ndarray, np.ndarray]], pixels: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Ray-cast world meshes from every pixel (or from the flat pixel indices ``pixels``).

    Returns flat arrays over the cast pixels (``N = H * W`` or ``len(pixels)``):
        ``t`` (N,) float32 hit distance in units of the z=1 ray (= camera depth, inf on miss),
        ``gid`` (N,) int32 mesh index (-1 on miss), ``prim`` (N,) uint32 triangle index,
        ``uv`` (N, 2) barycentric coordinates, ``normal`` (N, 3) face normals.
    """
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    for V, F in meshes:
        scene.add_triangles(o3d.core.Tensor(np.ascontiguousarray(V, dtype=np.float32)),
                            o3d.core.Tensor(np.ascontiguousarray(F, dtype=np.uint32)))
    d_w, _ = world_rays(camera)
    if pixels is not None:
        d_w = d_w[pixels]
    rays = np.empty((len(d_w), 6), dtype=np.float32)
    rays[:, :3] = camera.C
    rays[:, 3:] = d_w
    r = scene.cast_rays(o3d.core.Tensor(rays), nthreads=CAST_THREADS)
    return {
        "t": r["t_hit"].numpy(),
        "gid": r["geometry_ids"].numpy().view(np.int32),  # INVALID_ID (2^32 - 1) reads as -1
        "prim": r["primitive_ids"].numpy(),
        "uv": r["primitive_uvs"].numpy(),
        "normal": r["primitive_normals"].numpy().copy(),
    }


def shadow_map(s: Session, obj_V: np.ndarray, obj_F: np.ndarray, blur_px: float) -> np.ndarray:
    """``(H, W)`` float32 in [0, 1]: the object's cast shadow on the table plane, softened."""
    cam = s.camera
    L = np.asarray(s.light_dir)
    flat = obj_V - (obj_V[:, 2:3] / L[2]) * L[None, :]
    uv = cam.project(flat)
    m = np.zeros((cam.height, cam.width), np.uint8)
    tris = np.round(uv[obj_F] * 16).astype(np.int32)  # 4 fractional bits
    for t in tris:  # one convex fill per triangle: fillPoly's even-odd rule would cut overlaps
        cv2.fillConvexPoly(m, t, 255, lineType=cv2.LINE_8, shift=4)
    out = m.astype(np.float32) / 255.0
    if blur_px > 0:
        out = cv2.GaussianBlur(out, (0, 0), blur_px)
    return out


@dataclass(frozen=True)
class Material:
    """An object's surface colour: ``rgb`` everywhere, or a two-colour ``pattern`` painted in the
    object frame (so it moves with the object):

    * ``plain``: ``rgb``;
    * ``label``: an ``rgb2`` patch (ellipse of half-axes ``size_m``) on upward faces, centred;
    * ``stripes``: ``rgb2`` bands across the object's x axis, ``size_m[0]`` wide;
    * ``two_tone``: ``rgb2`` on the +x part beyond ``size_m[0]`` (a cap, a handle end).

    ``world_to_object`` (4, 4) maps world points into the object frame.
    """

    rgb: tuple[float, float, float]
    rgb2: tuple[float, float, float] = (1.0, 1.0, 1.0)
    pattern: str = "plain"
    size_m: tuple[float, float] = (0.02, 0.02)
    world_to_object: np.ndarray | None = None

    def albedo(self, points_w: np.ndarray, normals_w: np.ndarray) -> np.ndarray:
        """``(N, 3)`` float32 albedo at world points ``(N, 3)`` with unit normals ``(N, 3)``."""
        out = np.empty((len(points_w), 3), np.float32)
        out[:] = np.asarray(self.rgb, np.float32)
        if self.pattern == "plain" or self.world_to_object is None or not len(points_w):
            return out
        T = self.world_to_object
        p = points_w @ T[:3, :3].T + T[:3, 3]
        a, b = self.size_m
        if self.pattern == "label":
            nz = normals_w @ T[:3, :3].T[:, 2]
            sel = (nz > 0.9) & ((p[:, 0] / a) ** 2 + (p[:, 1] / b) ** 2 < 1.0)
        elif self.pattern == "stripes":
            sel = np.floor(p[:, 0] / a).astype(np.int64) % 2 == 0
        elif self.pattern == "two_tone":
            sel = p[:, 0] > a
        else:
            raise ValueError(f"unknown material pattern {self.pattern!r}")
        out[sel] = np.asarray(self.rgb2, np.float32)
        return out


@dataclass(frozen=True)
class TableView:
    """The session's empty table, shaded without shadow or vignetting (flat ``H * W`` arrays)."""

    kind: np.ndarray  # uint8 FLOOR / TABLE / NONE
    z_m: np.ndarray  # float32 camera depth, inf on miss
    light: np.ndarray  # float32 ambient + diffuse term
    albedo: np.ndarray  # (H * W, 3) float32


_TABLE_CACHE: dict[tuple, TableView] = {}


def _table_key(s: Session, tcfg) -> tuple:
    cam = s.camera
    return (s.number, s.texture_seed, cam.K.tobytes(), cam.R.tobytes(), cam.C.tobytes(), cam.width,
            cam.height, s.table_center_m, s.table_size_m, s.thickness_m, s.table_rgb, s.floor_rgb,
            s.light_dir, tcfg.ambient, tcfg.diffuse, tcfg.floor_texture)


def _lambert(n: np.ndarray, view_w: np.ndarray, L: np.ndarray, tcfg) -> np.ndarray:
    """Ambient + diffuse light for normals ``(N, 3)`` turned towards the viewer (in place)."""
    n[np.einsum("kc,kc->k", n, view_w) > 0] *= -1
    return tcfg.ambient + tcfg.diffuse * np.clip(n[:, 0] * L[0] + n[:, 1] * L[1] + n[:, 2] * L[2], 0.0, None)


def table_view(s: Session, tcfg) -> TableView:
    """The session's table view (cached per session: every scene of a session shares it)."""
    key = _table_key(s, tcfg)
    hit = _TABLE_CACHE.get(key)
    if hit is not None:
        return hit
    cam = s.camera
    h, w = cam.height, cam.width
    r = cast(cam, table_meshes(s))
    kind = np.full(h * w, NONE, np.uint8)
    kind[r["gid"] == 0] = FLOOR
    kind[r["gid"] == 1] = TABLE
    _, view_w = world_rays(cam)
    light = _lambert(r["normal"], view_w, np.asarray(s.light_dir, np.float32), tcfg)
    tex = 1.0 + tcfg.floor_texture * (0.7 * _texture(s.texture_seed, h, w, (12, 16))
                                      + 0.5 * _texture(s.texture_seed + 1, h, w, (120, 160)))
    albedo = np.asarray(s.floor_rgb, np.float32) * tex.reshape(-1, 1)
    table_px = kind == TABLE
    table_tex = 1.0 + 0.012 * _texture(s.texture_seed + 2, h, w, (6, 8)).reshape(-1)
    albedo[table_px] = np.asarray(s.table_rgb, np.float32) * table_tex[table_px, None]
    z = np.where(r["gid"] >= 0, r["t"], np.inf).astype(np.float32)
    view = TableView(kind, z, light.astype(np.float32), albedo.astype(np.float32))
    for arr in (view.kind, view.z_m, view.light, view.albedo):
        arr.setflags(write=False)
    if len(_TABLE_CACHE) >= 4:
        _TABLE_CACHE.pop(next(iter(_TABLE_CACHE)))
    _TABLE_CACHE[key] = view
    return view


def _window_pixels(camera: Camera, V: np.ndarray) -> np.ndarray:
    """Flat indices of the pixels whose centres can see the mesh: its projected bounding box."""
    uv = camera.project(V)
    x0, y0 = np.floor(uv.min(axis=0)).astype(int) - 1
    x1, y1 = np.ceil(uv.max(axis=0)).astype(int) + 1
    x0, y0 = max(x0, 0), max(y0, 0)
    x1, y1 = min(x1, camera.width - 1), min(y1, camera.height - 1)
    if x1 < x0 or y1 < y0:
        return np.zeros(0, np.int64)
    rows, cols = np.mgrid[y0:y1 + 1, x0:x1 + 1]
    return (rows * camera.width + cols).ravel()


def render(s: Session, obj: tuple[np.ndarray, np.ndarray, np.ndarray] | None, material: Material | None,
           tcfg) -> View:
    """Shade one view of the session, with the object ``(V, F, N)`` (world) or without it.

    The empty table comes from :func:`table_view`; rays are cast against the object only inside
    its projected bounding box (the object stands on the table, so where it is hit it is in
    front). Same result as casting every pixel against table and object together.

    Args:
        s: the session.
        obj: merged object mesh in world coordinates with per-vertex normals, or None.
        material: the object's surface colours (ignored without an object).
        tcfg: :class:`toolkit.synth.config.TableConfig` (lighting terms).
    """
    cam = s.camera
    h, w = cam.height, cam.width
    bg = table_view(s, tcfg)
    kind, z, light, albedo = bg.kind.copy(), bg.z_m.copy(), bg.light.copy(), bg.albedo.copy()
    obj_px = np.zeros(0, np.int64)
    if obj is not None:
        V, F, N = obj
        window = _window_pixels(cam, V)
        r = cast(cam, [(V, F)], window)
        hit = r["gid"] == 0
        obj_px = window[hit]
        tri = F[r["prim"][hit]]
        uvb = r["uv"][hit]
        wts = np.column_stack([1 - uvb[:, 0] - uvb[:, 1], uvb[:, 0], uvb[:, 1]]).astype(np.float32)
        n = np.einsum("kj,kjc->kc", wts, N[tri].astype(np.float32))
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
        _, view_w = world_rays(cam)
        L = np.asarray(s.light_dir, np.float32)
        sh = shadow_map(s, V, F, tcfg.shadow_blur_px).reshape(-1)
        light *= 1.0 - tcfg.shadow_strength * sh
        light[obj_px] = _lambert(n, view_w[obj_px], L, tcfg)
        hit_w = cam.C + world_rays(cam)[0][obj_px] * r["t"][hit][:, None]
        albedo[obj_px] = material.albedo(hit_w, n)
        kind[obj_px] = OBJECT
        z[obj_px] = r["t"][hit]
    shade = albedo * light[:, None]
    if len(obj_px):
        half = L[None, :] - view_w[obj_px]
        half /= np.linalg.norm(half, axis=1, keepdims=True)
        spec = np.clip(np.einsum("kc,kc->k", n, half), 0, None) ** tcfg.shininess
        shade[obj_px] += tcfg.specular * spec[:, None]
    shade *= (1.0 - tcfg.vignetting * _radial2(w, h)).reshape(-1, 1)
    shade *= np.asarray(s.light_rgb, np.float32)
    return View(np.clip(shade, 0, 1).reshape(h, w, 3), z.reshape(h, w), kind.reshape(h, w))


def to_uint8(shade: np.ndarray, rng: np.random.Generator, blur_px: float, sigma: float) -> np.ndarray:
    """Camera output: blur, gaussian noise (0..255 units), 8-bit RGB ``(H, W, 3)``."""
    img = shade * 255.0
    if blur_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur_px)
    img += rng.standard_normal(img.shape, dtype=np.float32) * np.float32(sigma)
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


def depth_holes(kind: np.ndarray, rng: np.random.Generator, ncfg) -> np.ndarray:
    """``(H, W)`` bool: pixels whose depth the sensor misses (object borders, parallax band, dropouts)."""
    obj = (kind == OBJECT).astype(np.uint8)
    k3 = np.ones((3, 3), np.uint8)
    inner = (obj > 0) & (cv2.erode(obj, k3) == 0)
    outer = (cv2.dilate(obj, k3) > 0) & (obj == 0)
    u = rng.random(kind.shape)
    holes = (inner | outer) & (u < ncfg.edge_hole_prob)
    band = np.zeros(kind.shape, bool)
    o = obj > 0
    for k in range(1, int(ncfg.shadow_band_px) + 1):
        band[:, :-k] |= o[:, k:]
    band &= ~o
    holes |= band & (rng.random(kind.shape) < ncfg.shadow_band_prob)
    holes |= rng.random(kind.shape) < ncfg.dropout_prob
    return holes


def noisy_depth(z_m: np.ndarray, rng: np.random.Generator, ncfg) -> np.ndarray:
    """Depth with Kinect-like noise ``sigma = a + b (z - 0.4)^2`` (inf stays inf)."""
    sigma = ncfg.depth_sigma_m + ncfg.depth_sigma_quad * (np.where(np.isfinite(z_m), z_m, 0.4) - 0.4) ** 2
    noise = rng.standard_normal(z_m.shape, dtype=np.float32) * sigma
    return np.where(np.isfinite(z_m), z_m + noise, np.inf).astype(np.float64)
