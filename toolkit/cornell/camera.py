"""Cornell's camera model: the one home of the assumed intrinsics and of the dataset calibration.

Cornell ships no intrinsics, and its common ``d.tiff`` holds the Euclidean range of each point
from the **robot frame's origin**, not from the camera (``datasets/CAMERA.md``). A
:class:`CornellCamera` models that: a pinhole camera (``fx = fy``, principal point ``cx, cy``
in corner-origin pixels, :mod:`toolkit.geometry`) whose ranges are measured from a point
``range_origin_m`` given in the camera frame. Pixel ``(col, row)`` has the unit ray ``d``
through ``(col + 0.5, row + 0.5)``; its point is ``p = t d`` with ``|t d - o| = range``, so
``t = d.o + sqrt((d.o)^2 - |o|^2 + range^2)`` (:func:`range_to_cloud`). With ``o = 0`` this is
the plain range back-projection of :func:`toolkit.pointcloud.depth_to_cloud`.

* :data:`NOMINAL` is the documented approximation (580 px, origin at the camera).
* :func:`estimate_calibration` recovers ``o`` and ``f`` from the scenes' depth images by making
  the table flat: least squares over table pixels (a plane per scene, one camera for all).
* :func:`save_calibration` / :func:`load_calibration` write and read the dataset calibration
  file ``ROOT/cornell_camera.json`` (:data:`CALIBRATION_FILE`); :func:`camera_for` picks the
  camera a planner uses (a file, the root's file, or the nominal approximation).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from toolkit.errors import InputFileError, UserError

__all__ = ["CornellCamera", "NOMINAL", "CALIBRATION_FILE", "FORMAT", "range_to_cloud",
           "ranges_from_points", "table_flatness", "estimate_calibration", "save_calibration",
           "load_calibration", "camera_for"]

CALIBRATION_FILE = "cornell_camera.json"
FORMAT = "grasptk-cornell-camera/1"


@dataclass(frozen=True)
class CornellCamera:
    """A pinhole camera whose range image is measured from ``range_origin_m``.

    Attributes:
        fx, fy: focal lengths (px).
        cx, cy: principal point in corner-origin pixel coordinates.
        k1: radial term of the rays (:func:`pixel_rays`; 0 = pinhole).
        range_origin_m: ``(3,)`` the point ranges are measured from, in the camera frame (m).
        source: where the model comes from (``nominal``, a file path).
    """

    fx: float = 580.0
    fy: float = 580.0
    cx: float = 320.0
    cy: float = 240.0
    k1: float = 0.0
    range_origin_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    source: str = "nominal"
    report: dict = field(default_factory=dict, compare=False)

    @property
    def K(self) -> np.ndarray:
        """``(3, 3)`` intrinsics."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


#: The documented approximation (datasets/CAMERA.md): the Kinect v1 depth camera's nominal
#: focal length, principal point at the image centre, ranges measured from the camera.
NOMINAL = CornellCamera()


def _normalised(width: int, height: int, camera: CornellCamera) -> tuple[np.ndarray, np.ndarray]:
    u = np.arange(width, dtype=np.float64) + 0.5
    v = np.arange(height, dtype=np.float64) + 0.5
    return np.meshgrid((u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy)


def pixel_rays(width: int, height: int, camera: CornellCamera) -> np.ndarray:
    """``(H, W, 3)`` unit rays through the pixel centres ``(col + 0.5, row + 0.5)``.


    The normalised coordinates ``(x_n, y_n)`` are scaled by ``1 + k1 r_n^2`` (``r_n^2 = x_n^2 +
    y_n^2``), the first radial term of a lens model.
    """
    xn, yn = _normalised(width, height, camera)
    s = 1.0 + camera.k1 * (xn * xn + yn * yn)
    d = np.stack([xn * s, yn * s, np.ones_like(xn)], axis=-1)
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def _points_on_rays(rays: np.ndarray, range_m: np.ndarray, origin_m) -> np.ndarray:
    """``(..., 3)`` points ``t d`` with ``|t d - o| = range`` (NaN where there is no solution)."""
    o = np.asarray(origin_m, dtype=np.float64)
    do = rays @ o
    disc = do * do - float(o @ o) + range_m * range_m
    with np.errstate(invalid="ignore"):
        t = do + np.sqrt(np.where(disc >= 0, disc, np.nan))
        t = np.where(np.isfinite(range_m) & (range_m > 0) & (t > 0), t, np.nan)
    return rays * t[..., None]


def range_to_cloud(range_m: np.ndarray, camera: CornellCamera = NOMINAL) -> np.ndarray:
    """Back-project a range image with a :class:`CornellCamera`.

    Args:
        range_m: ``(H, W)`` ranges (m) from ``camera.range_origin_m``; non-finite or ``<= 0``
            values are holes.
        camera: the model.

    Returns:
        ``(H, W, 3)`` float64 points in the camera frame (m), NaN at holes.
    """
    r = np.asarray(range_m, dtype=np.float64)
    if r.ndim != 2:
        raise UserError(f"a range image must be 2D, got shape {r.shape}")
    rays = pixel_rays(r.shape[1], r.shape[0], camera)
    return _points_on_rays(rays, r, camera.range_origin_m)


def ranges_from_points(points_m: np.ndarray, origin_m) -> np.ndarray:
    """``(...)`` distances of camera-frame points ``(..., 3)`` from ``origin_m`` (the inverse
    of :func:`range_to_cloud`, used to render test scenes)."""
    return np.linalg.norm(np.asarray(points_m) - np.asarray(origin_m, dtype=np.float64), axis=-1)


# --------------------------------------------------------------------------------------------
# calibration by a flat table


def _plane_residuals(points_m: np.ndarray) -> np.ndarray:
    """Distances of ``(N, 3)`` points to their total-least-squares plane."""
    c = points_m.mean(axis=0)
    q = points_m - c
    _, vecs = np.linalg.eigh(q.T @ q)
    return q @ vecs[:, 0]


def table_flatness(ranges: list[np.ndarray], pixels: list[np.ndarray], camera: CornellCamera) -> float:
    """RMS distance (m) of the given table pixels to a plane fitted per scene.

    Args:
        ranges: per scene, the ``(H, W)`` range image.
        pixels: per scene, ``(K,)`` flat pixel indices ``row * W + col`` of table pixels.
        camera: the model the points are back-projected with.
    """
    res = [_plane_residuals(range_to_cloud(r, camera).reshape(-1, 3)[px])
           for r, px in zip(ranges, pixels) if len(px) >= 3]
    if not res:
        return float("nan")
    return float(np.sqrt(np.mean(np.concatenate(res) ** 2)))


def _table_pixels(range_m: np.ndarray, camera: CornellCamera, stride: int,
                  band_m: float) -> np.ndarray:
    """Table pixels of one scene under a camera guess: the pixels (on a ``stride`` grid) within
    ``band_m`` of a robust quadratic surface around the dominant plane.

    Objects, walls and the floor beyond the table stand out of the band; the guess's remaining
    bending is absorbed by the quadric, so the selection covers the whole table whatever the
    guess (a selection by distance to a *plane* under the guess would keep only the part of the
    table the guess already makes flat, and hold the fit in that guess's basin).
    """
    from toolkit import pointcloud as pc

    org = range_to_cloud(range_m, camera)
    h, w = range_m.shape
    grid = np.zeros((h, w), bool)
    grid[stride // 2::stride, stride // 2::stride] = True
    flat = org.reshape(-1, 3)
    cand = np.flatnonzero(grid.reshape(-1) & np.all(np.isfinite(flat), axis=1))
    if len(cand) < 50:
        return np.zeros(0, np.int64)
    pts = flat[cand]
    fit = pc.fit_plane_ransac(pts, 0.02, 300, seed=0)
    if fit is None:
        return np.zeros(0, np.int64)
    hgt = pc.quadric_heights(pts, fit[0], (0.05, 0.02, 0.01))
    return cand[np.abs(hgt) <= band_m]


def _subset(pixels: np.ndarray, n_max: int, rng: np.random.Generator) -> np.ndarray:
    """At most ``n_max`` of ``pixels`` (a seeded random subset, sorted)."""
    return np.sort(rng.choice(pixels, n_max, replace=False)) if len(pixels) > n_max else pixels


def estimate_calibration(ranges: list[np.ndarray], start: CornellCamera = NOMINAL, *,
                         stride: int = 8, band_m: float = 0.01, rounds: int = 10,
                         max_pixels_per_scene: int = 3000, fit_focal: bool = True,
                         fit_radial: bool = False, seed: int = 0,
                         tol_origin_m: float = 5e-4, tol_focal_px: float = 0.5) -> CornellCamera:
    """Recover the range origin and the focal length behind range images by making the table flat.

    One camera for all the scenes, one plane per scene (eliminated: each evaluation fits the
    scene's plane by total least squares). Rounds of ``scipy.optimize.least_squares`` (soft L1
    loss, 3 mm scale) on the table pixels; before each round the table pixels are selected
    again under the current camera as those within ``band_m`` of a quadratic surface
    (:func:`_table_pixels`: the whole table, not only the part the current camera already
    makes flat). The rounds stop when the camera moves less than ``tol_origin_m`` and
    ``tol_focal_px``. The principal point stays at ``start``'s (fitting it too is
    ill-conditioned: on the Cornell sample it runs to any bound given).

    On the Cornell sample this matters: a plane-band selection held the fit at a camera leaving
    a 4.5 mm RMS bowl (about a third of the table more than 1 cm off and dropped); the quadric
    selection reaches 1.5 mm over the whole table (``datasets/CAMERA.md``).

    Args:
        ranges: ``(H, W)`` range images (m), e.g. Cornell ``d.tiff`` files of one rig.
        start: the first guess (and the fixed principal point).
        stride: pixel grid step of the candidate table pixels.
        band_m: table pixels lie within this distance of their scene's quadric.
        rounds: at most this many select / fit rounds.
        max_pixels_per_scene: table pixels kept per scene (a seeded random subset).
        fit_focal: also fit ``f`` (``fx = fy``); else only the range origin.
        fit_radial: also fit the radial term ``k1`` (with ``fit_focal``).
        seed: the seed of the pixel subsets.
        tol_origin_m, tol_focal_px: convergence of the rounds.

    Returns:
        The fitted :class:`CornellCamera`, ``report`` holding the table's RMS flatness before
        (``start``) and after on the same final table pixels, the pixel, scene and round counts.

    Raises:
        UserError: no scene with enough table pixels.
    """
    from scipy.optimize import least_squares

    rng = np.random.default_rng(seed)
    ranges = [np.asarray(r, dtype=np.float64) for r in ranges]
    h, w = ranges[0].shape

    def camera_of(x) -> CornellCamera:
        return replace(start, fx=float(x[3]), fy=float(x[3]) * start.fy / start.fx, k1=float(x[4]),
                       range_origin_m=tuple(float(v) for v in x[:3]))

    def select(cam: CornellCamera) -> dict[int, np.ndarray]:
        sel = {k: _subset(_table_pixels(r, cam, stride, band_m), max_pixels_per_scene, rng)
               for k, r in enumerate(ranges)}
        return {k: v for k, v in sel.items() if len(v) >= 100}

    def residuals(x, sel):
        cam = camera_of(x)
        rays = pixel_rays(w, h, cam).reshape(-1, 3)
        out = []
        for k, px in sel.items():
            p = _points_on_rays(rays[px], ranges[k].reshape(-1)[px], cam.range_origin_m)
            ok = np.isfinite(p[:, 0])  # a range the origin cannot reach: a fixed 5 cm residual
            res = np.full(len(p), 0.05)
            if np.count_nonzero(ok) >= 3:
                res[ok] = _plane_residuals(p[ok])
            out.append(res)
        return np.concatenate(out)

    # the free parameters: the range origin, then the focal length, then k1
    n_free = 3 + (1 if fit_focal else 0) + (1 if fit_focal and fit_radial else 0)
    x = np.array([*start.range_origin_m, start.fx, start.k1], dtype=np.float64)
    lo = np.array([-2.0, -2.0, -2.0, 0.5 * start.fx, -3.0])
    hi = np.array([2.0, 2.0, 2.0, 2.0 * start.fx, 3.0])
    n_rounds = 0
    while n_rounds < max(1, rounds):
        n_rounds += 1
        sel = select(camera_of(x))
        if not sel:
            raise UserError("calibration: no scene has enough table pixels")
        fixed = x[n_free:]
        sol = least_squares(lambda v, s=sel, fx=fixed: residuals(np.r_[v, fx], s), x[:n_free],
                            loss="soft_l1", f_scale=0.003, x_scale="jac",
                            bounds=(lo[:n_free], hi[:n_free]))
        moved_m = float(np.max(np.abs(sol.x[:3] - x[:3])))
        moved_px = float(abs(sol.x[3] - x[3])) if fit_focal else 0.0
        x = np.r_[sol.x, fixed]
        if moved_m < tol_origin_m and moved_px < tol_focal_px:
            break
    cam = camera_of(x)
    final = select(cam)
    if not final:
        raise UserError("calibration: the table pixels vanished during the fit")
    rs = [ranges[k] for k in final]
    px = list(final.values())
    report = {"rms_before_m": round(table_flatness(rs, px, start), 6),
              "rms_after_m": round(table_flatness(rs, px, cam), 6),
              "n_scenes": len(final), "n_pixels": int(sum(len(p) for p in px)),
              "n_rounds": n_rounds, "band_m": band_m, "stride_px": stride, "seed": seed,
              "fit_focal": fit_focal, "fit_radial": fit_radial,
              "start": {"fx": start.fx, "range_origin_m": list(start.range_origin_m)}}
    return replace(cam, source="estimated", report=report)


# --------------------------------------------------------------------------------------------
# the dataset calibration file


def save_calibration(path: str | os.PathLike, camera: CornellCamera) -> Path:
    """Write ``camera`` as a calibration file (JSON, atomically); returns the path."""
    from toolkit.io import atomic_write_json

    p = Path(path)
    data = {"format": FORMAT, "fx": camera.fx, "fy": camera.fy, "cx": camera.cx, "cy": camera.cy,
            "k1": camera.k1,
            "range_origin_m": [float(v) for v in camera.range_origin_m], "report": camera.report,
            "note": "ranges of d.tiff are measured from range_origin_m (camera frame, metres); "
                    "pixel (col, row) centre at (col + 0.5, row + 0.5)"}
    atomic_write_json(p, data)
    return p


def load_calibration(path: str | os.PathLike) -> CornellCamera:
    """Read a calibration file written by :func:`save_calibration`.

    Raises:
        InputFileError: missing, not JSON, another format, or bad values.
    """
    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise InputFileError(p, f"cannot read ({exc.strerror or exc})") from None
    except ValueError as exc:
        raise InputFileError(p, f"not valid JSON ({exc})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise InputFileError(p, f"not a Cornell camera calibration (format {FORMAT!r})")
    try:
        vals = [float(data[k]) for k in ("fx", "fy", "cx", "cy")]
        origin = tuple(float(v) for v in data["range_origin_m"])
    except (KeyError, TypeError, ValueError) as exc:
        raise InputFileError(p, f"bad calibration values ({exc.__class__.__name__}: {exc})") from None
    if len(origin) != 3 or not all(math.isfinite(v) for v in (*vals, *origin)) or min(vals[:2]) <= 0:
        raise InputFileError(p, "bad calibration values (need fx, fy > 0 and a 3-vector range_origin_m)")
    report = data.get("report") if isinstance(data.get("report"), dict) else {}
    try:
        k1 = float(data.get("k1", 0.0))
    except (TypeError, ValueError):
        raise InputFileError(p, "bad calibration value k1") from None
    return CornellCamera(*vals, k1=k1, range_origin_m=origin, source=str(p), report=report)


def camera_for(root: str | os.PathLike | None, choice: str = "auto") -> CornellCamera:
    """The camera a planner uses for a Cornell root.

    Args:
        root: the dataset root (or None).
        choice: ``"auto"`` (``ROOT/cornell_camera.json`` when present, else :data:`NOMINAL`),
            ``"nominal"``, or a calibration file's path.
    """
    if choice == "nominal":
        return NOMINAL
    if choice and choice != "auto":
        return load_calibration(choice)
    if root is not None and (Path(root) / CALIBRATION_FILE).is_file():
        return load_calibration(Path(root) / CALIBRATION_FILE)
    return NOMINAL

