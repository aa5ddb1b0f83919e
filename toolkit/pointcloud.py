"""The Open3D boundary: point-cloud files, depth -> cloud, scene segmentation, normals, curvature.

Everything here works on numpy arrays in **metres** (``(N, 3)`` float64, camera frame: x right,
y down, z forward, unless a file says otherwise); Open3D objects never leave this module, and
``open3d`` is imported inside the functions that need it.

* :func:`read_cloud` reads PCD (ASCII, binary, binary_compressed; organized clouds with NaN
  holes) with the project's one PCD reader (:mod:`toolkit.pcd`), and PLY with Open3D; a
  truncated or empty file is an :class:`~toolkit.errors.InputFileError`.
* :func:`depth_to_cloud` turns a depth image (Cornell's derived ``d.tiff`` holds the Euclidean
  *range* ``|p|``, not z) into an organized ``(H, W, 3)`` cloud with a pinhole camera. Pixel
  ``(col, row)`` is sampled at its centre ``(col + 0.5, row + 0.5)``, the convention of
  :mod:`toolkit.geometry` (origin at the top-left pixel corner), so
  :func:`toolkit.geometry.project_points` inverts it exactly.
* :func:`segment_cloud` is the segmentation both 3D planners' papers use: range crop, RANSAC
  table plane, points above it, Euclidean clustering (DBSCAN on voxel centroids), radius outlier
  removal, optional smoothing.
* :func:`normals_and_curvature` gives per-point normals and the surface variation
  ``l0 / (l0 + l1 + l2)`` (Pauly et al. 2002), vectorised over the cloud.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from toolkit.config import num
from toolkit.errors import InputFileError, UserError
from toolkit.pcd import PcdHeader, decode_rgb

__all__ = [
    "Cloud",
    "PcdInfo",
    "read_pcd_info",
    "read_cloud",
    "depth_to_cloud",
    "intrinsics_matrix",
    "cornell_cloud_to_m",
    "crop_range",
    "fit_plane_ransac",
    "plane_distances",
    "CloudSegmentConfig",
    "Segmentation",
    "segment_cloud",
    "cluster_points",
    "remove_radius_outliers",
    "smooth_points",
    "normals_and_curvature",
    "pca",
    "nearest_distances",
    "voxel_grid",
    "refine_plane_lsq",
    "orient_plane_towards",
    "object_up",
    "quadric_heights",
    "local_ground",
]

# a cloud whose coordinates exceed this many "metres" is taken to be in mm
MM_GUESS_ABS_M = 50.0
MAX_PLANE_EVAL_POINTS = 6_000  # RANSAC plane hypotheses are scored on at most this many points
MAX_PLANE_REFINE_POINTS = 50_000  # and refined by least squares on at most this many


# --------------------------------------------------------------------------------------------
# files


@dataclass(frozen=True)
class Cloud:
    """A point cloud read from a file.

    Attributes:
        points_m: ``(N, 3)`` float64 finite points in metres.
        colors: ``(N, 3)`` float64 RGB in ``[0, 1]``, or None.
        index: ``(N,)`` int64 position of each point in the file (``row * width + col`` for
            organized clouds); NaN/inf points are dropped and skipped in this numbering.
        shape: ``(height, width)`` when the file is organized (height > 1), else None.
        source: the file path.
    """

    points_m: np.ndarray = field(repr=False)
    colors: np.ndarray | None = field(default=None, repr=False)
    index: np.ndarray | None = field(default=None, repr=False)
    shape: tuple[int, int] | None = None
    source: str = ""

    def __len__(self) -> int:
        return len(self.points_m)


#: The PCD header type (one PCD reader: :mod:`toolkit.pcd`).
PcdInfo = PcdHeader


def read_pcd_info(path: str | os.PathLike) -> PcdInfo:
    """Parse a PCD header and check that the body holds ``POINTS`` points.

    Raises:
        InputFileError: empty file, bad header, or a body shorter than the header promises.
    """
    return _read_pcd(Path(path))[0]


def _read_pcd(p: Path) -> tuple[PcdHeader, dict[str, np.ndarray]]:
    from toolkit.pcd import read_pcd

    return read_pcd(p)


def _scale_to_m(points: np.ndarray, units: str, source: str) -> np.ndarray:
    if units == "m":
        return points
    if units == "mm":
        return points / 1000.0
    if units != "auto":
        raise UserError(f"units must be 'auto', 'm' or 'mm', got {units!r}")
    if len(points) and float(np.max(np.abs(points))) > MM_GUESS_ABS_M:
        return points / 1000.0
    return points


def read_cloud(path: str | os.PathLike, units: str = "auto") -> Cloud:
    """Read a ``.pcd`` or ``.ply`` point cloud.

    Args:
        path: the file.
        units: ``"m"``, ``"mm"`` or ``"auto"`` (mm when some coordinate exceeds 50, which no
            tabletop scene in metres does).

    Returns:
        The finite points in metres, with colours when the file has them.

    Raises:
        InputFileError: missing, empty, truncated or unreadable file, or no finite point.
    """
    p = Path(path)
    if not p.is_file():
        raise InputFileError(p, "file not found")
    ext = p.suffix.lower()
    shape = None
    if ext == ".pcd":
        header, cols = _read_pcd(p)
        if header.points == 0:
            raise InputFileError(p, "the cloud has no points")
        pts = np.column_stack([cols["x"], cols["y"], cols["z"]]).astype(np.float64)
        colour = next((f for f in ("rgb", "rgba") if f in cols), None)
        colors = None if colour is None else \
            decode_rgb(cols[colour], header.types[header.fields.index(colour)]).astype(np.float64) / 255.0
        shape = (header.height, header.width) if header.height > 1 else None
    elif ext == ".ply":
        import open3d as o3d

        if p.stat().st_size == 0:
            raise InputFileError(p, "empty file")
        with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
            pcd = o3d.io.read_point_cloud(str(p), remove_nan_points=False, remove_infinite_points=False)
        pts = np.asarray(pcd.points, dtype=np.float64)
        if len(pts) == 0:
            raise InputFileError(p, "Open3D read no points (corrupt or unsupported file)")
        colors = np.asarray(pcd.colors, dtype=np.float64) if pcd.has_colors() else None
    else:
        raise InputFileError(p, f"unsupported point-cloud format {ext!r} (use .pcd or .ply)")
    ok = np.all(np.isfinite(pts), axis=1)
    if not ok.any():
        raise InputFileError(p, "every point is NaN or infinite")
    index = np.flatnonzero(ok).astype(np.int64)
    pts = _scale_to_m(pts[ok], units, str(p))
    return Cloud(pts, None if colors is None else colors[ok], index, shape, str(p))


# --------------------------------------------------------------------------------------------
# depth images and Cornell clouds


def intrinsics_matrix(fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    """The ``(3, 3)`` pinhole matrix ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``."""
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def depth_to_cloud(depth, K, depth_is_range: bool = True) -> np.ndarray:
    """Back-project a depth image to an organized cloud.

    Args:
        depth: ``(H, W)`` depth in metres; non-finite or ``<= 0`` values are holes.
        K: ``(3, 3)`` intrinsics; pixel ``(col, row)`` is sampled at ``(col + 0.5, row + 0.5)``.
        depth_is_range: True when values are Euclidean ranges ``|p|`` (Cornell's derived
            ``d.tiff``); z is then ``range / |(x_n, y_n, 1)|`` along each pixel's ray. False
            when values are already z.

    Returns:
        ``(H, W, 3)`` float64 points in metres, NaN at holes.
    """
    d = np.asarray(depth, dtype=np.float64)
    if d.ndim != 2:
        raise UserError(f"depth must be a 2D image, got shape {d.shape}")
    K = np.asarray(K, dtype=np.float64)
    h, w = d.shape
    u = np.arange(w, dtype=np.float64) + 0.5
    v = np.arange(h, dtype=np.float64) + 0.5
    xn = (u[None, :] - K[0, 2]) / K[0, 0]
    yn = (v[:, None] - K[1, 2]) / K[1, 1]
    xn, yn = np.broadcast_arrays(xn, yn)
    z = d / np.sqrt(xn * xn + yn * yn + 1.0) if depth_is_range else d.copy()
    z = np.where(np.isfinite(z) & (z > 0), z, np.nan)
    return np.stack([xn * z, yn * z, z], axis=-1)


def cornell_cloud_to_m(cloud) -> tuple[np.ndarray, np.ndarray]:
    """A reader :class:`~toolkit.cornell.CornellCloud` -> ``(points_m (N, 3), index (N,))``.

    Non-finite points are dropped; ``index`` (``row * 640 + col``) keeps each point's pixel.
    """
    pts = np.asarray(cloud.points_mm, dtype=np.float64) / 1000.0
    ok = np.all(np.isfinite(pts), axis=1)
    return pts[ok], np.asarray(cloud.index, dtype=np.int64)[ok]


# --------------------------------------------------------------------------------------------
# small numpy helpers


def _o3d_cloud(points_m: np.ndarray):
    import open3d as o3d

    pcd = o3d.geometry.PointCloud()
    pcd.points = o3d.utility.Vector3dVector(np.ascontiguousarray(points_m, dtype=np.float64))
    return pcd


def pca(points_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centroid and principal axes of ``(N, 3)`` points.

    Returns:
        ``centroid (3,)``, ``eigenvalues (3,)`` ascending (variances, m^2) and
        ``axes (3, 3)`` whose columns are the matching unit eigenvectors.
    """
    c = points_m.mean(axis=0)
    q = points_m - c
    cov = q.T @ q / max(len(points_m), 1)
    vals, vecs = np.linalg.eigh(cov)
    return c, np.maximum(vals, 0.0), vecs


def nearest_distances(query_m: np.ndarray, points_m: np.ndarray) -> np.ndarray:
    """``(M,)`` distance from each query point to its nearest point of ``(N, 3)`` ``points_m``."""
    from scipy.spatial import cKDTree

    q = np.asarray(query_m, dtype=np.float64).reshape(-1, 3)
    if len(points_m) == 0:
        return np.full(len(q), np.inf)
    d, _ = cKDTree(points_m).query(q)
    return d


def crop_range(points_m: np.ndarray, min_z_m: float, max_z_m: float) -> np.ndarray:
    """``(N,)`` bool: finite points with ``min_z_m < z <= max_z_m`` (the paper's ``p_z > 1 m`` crop)."""
    p = np.asarray(points_m)
    ok = np.all(np.isfinite(p), axis=1)
    z = np.where(ok, p[:, 2], np.nan)
    with np.errstate(invalid="ignore"):
        return ok & (z > min_z_m) & (z <= max_z_m)


# --------------------------------------------------------------------------------------------
# planes


def _plane_hypotheses(points_m: np.ndarray, n_hyp: int, rng) -> tuple[np.ndarray, np.ndarray]:
    """Planes through random 3-point samples: ``(normals (H, 3), offsets (H,))``, degenerate
    samples dropped."""
    idx = rng.integers(0, len(points_m), size=(int(n_hyp), 3))
    a, b, c = points_m[idx[:, 0]], points_m[idx[:, 1]], points_m[idx[:, 2]]
    n = np.cross(b - a, c - a)
    norm = np.linalg.norm(n, axis=1)
    ok = norm > 1e-12
    n = n[ok] / norm[ok, None]
    return n, -np.einsum("ij,ij->i", n, a[ok])


def _count_inliers(points_m: np.ndarray, normals: np.ndarray, offsets: np.ndarray,
                   threshold_m: float, chunk: int = 64) -> np.ndarray:
    """``(H,)`` number of ``points_m`` within ``threshold_m`` of each hypothesis."""
    counts = np.zeros(len(normals), np.int64)
    for s in range(0, len(normals), chunk):
        d = points_m @ normals[s:s + chunk].T + offsets[s:s + chunk]
        counts[s:s + chunk] = np.count_nonzero(np.abs(d) <= threshold_m, axis=0)
    return counts


def fit_plane_ransac(points_m: np.ndarray, threshold_m: float, iterations: int = 500,
                     seed: int = 0, max_eval_points: int = MAX_PLANE_EVAL_POINTS
                     ) -> tuple[np.ndarray, np.ndarray] | None:
    """RANSAC plane scored on points (not area), refined by least squares on its inliers.

    Hypotheses come from 3-point samples of a numpy generator seeded with ``seed`` and are
    counted on at most ``max_eval_points`` points drawn with the same generator, so the same
    input and seed always give the same plane (Open3D's ``segment_plane`` is multi-threaded and
    is not reproducible across runs).

    Args:
        points_m: ``(N, 3)``.
        threshold_m: inlier distance.
        iterations: RANSAC hypotheses.
        seed: the random seed.
        max_eval_points: hypotheses are scored on a random subset of this many points.

    Returns:
        ``(plane (4,), inliers (K,) int64)`` with ``plane = (a, b, c, d)``, unit normal, or None
        when there are fewer than 3 points or no plane.
    """
    p = np.asarray(points_m, dtype=np.float64)
    if len(p) < 3:
        return None
    rng = np.random.default_rng(int(seed))
    ev = p if len(p) <= max_eval_points else p[np.sort(rng.choice(len(p), max_eval_points, replace=False))]
    normals, offsets = _plane_hypotheses(ev, iterations, rng)
    if len(normals) == 0:
        return None
    best = int(np.argmax(_count_inliers(ev, normals, offsets, threshold_m)))
    plane = np.r_[normals[best], offsets[best]]
    # least squares on the inliers (of a seeded subset of at most MAX_PLANE_REFINE_POINTS) in
    # shrinking bands: a wide band's slab of a plane is tilted by whatever stands within it
    # (objects' bottoms), a narrow one around a refined plane is not
    ref = p if len(p) <= MAX_PLANE_REFINE_POINTS else \
        p[np.sort(rng.choice(len(p), MAX_PLANE_REFINE_POINTS, replace=False))]
    n_inl = int(np.count_nonzero(np.abs(plane_distances(ref, plane)) <= threshold_m))
    if n_inl < 3:
        return None
    for band in (threshold_m, threshold_m / 2.0, threshold_m / 4.0):
        sel = np.flatnonzero(np.abs(plane_distances(ref, plane)) <= band)
        if len(sel) < max(3, n_inl // 4):
            break
        plane = refine_plane_lsq(ref[sel])
    inliers = np.flatnonzero(np.abs(plane_distances(p, plane)) <= threshold_m)
    return plane, inliers


def refine_plane_lsq(points_m: np.ndarray) -> np.ndarray:
    """Total least-squares plane ``(a, b, c, d)`` through ``(N, 3)`` points (unit normal)."""
    c, _, axes = pca(points_m)
    n = axes[:, 0]
    return np.array([n[0], n[1], n[2], -float(n @ c)])


def plane_distances(points_m: np.ndarray, plane) -> np.ndarray:
    """``(N,)`` signed distances ``n . p + d`` to a unit-normal plane."""
    plane = np.asarray(plane, dtype=np.float64)
    return np.asarray(points_m) @ plane[:3] + plane[3]


def orient_plane_towards(plane, viewpoint_m) -> np.ndarray:
    """The same plane with its normal flipped, if needed, so the viewpoint has positive distance."""
    plane = np.asarray(plane, dtype=np.float64)
    return -plane if float(plane[:3] @ np.asarray(viewpoint_m) + plane[3]) < 0 else plane


# --------------------------------------------------------------------------------------------
# clustering, outliers, smoothing


def voxel_grid(points_m: np.ndarray, voxel_m: float) -> tuple[np.ndarray, np.ndarray]:
    """``(inverse (N,), centroids (V, 3))`` of a voxel grid of size ``voxel_m``."""
    keys = np.floor(points_m / voxel_m).astype(np.int64)
    keys -= keys.min(axis=0)
    span = keys.max(axis=0) + 1
    flat = (keys[:, 0] * span[1] + keys[:, 1]) * span[2] + keys[:, 2]
    _, inverse, counts = np.unique(flat, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    sums = np.stack([np.bincount(inverse, weights=points_m[:, i], minlength=len(counts))
                     for i in range(3)], axis=1)
    return inverse, sums / counts[:, None]


def cluster_points(points_m: np.ndarray, tolerance_m: float, min_points: int,
                   voxel_m: float = 0.0) -> list[np.ndarray]:
    """Euclidean cluster extraction: DBSCAN with ``eps = tolerance_m`` (Open3D ``cluster_dbscan``).

    With ``voxel_m > 0`` the clustering runs on voxel centroids and every point takes its voxel's
    cluster (much faster on dense clouds, same result when ``voxel_m`` is well below the
    tolerance).

    Returns:
        Index arrays into ``points_m``, one per cluster of at least ``min_points`` points,
        largest first.
    """
    if len(points_m) == 0:
        return []
    if voxel_m > 0:
        inverse, centroids = voxel_grid(points_m, voxel_m)
    else:
        inverse, centroids = np.arange(len(points_m)), points_m
    pcd = _o3d_cloud(centroids)
    labels_v = np.asarray(pcd.cluster_dbscan(eps=float(tolerance_m), min_points=1), dtype=np.int64)
    labels = labels_v[inverse]
    out = []
    for lab in np.unique(labels[labels >= 0]):
        idx = np.flatnonzero(labels == lab)
        if len(idx) >= min_points:
            out.append(idx)
    out.sort(key=len, reverse=True)
    return out


def remove_radius_outliers(points_m: np.ndarray, radius_m: float, min_neighbors: int) -> np.ndarray:
    """``(K,)`` indices of the points with at least ``min_neighbors`` others within ``radius_m``.

    The radius outlier filter of PCL/Open3D, computed as "the ``min_neighbors``-th nearest other
    point is within ``radius_m``" (the same test, with a k-nearest query instead of a radius one).
    """
    from scipy.spatial import cKDTree

    if len(points_m) == 0 or min_neighbors <= 0:
        return np.arange(len(points_m))
    if len(points_m) <= min_neighbors:
        return np.zeros(0, dtype=np.int64)
    d, _ = cKDTree(points_m).query(points_m, k=int(min_neighbors) + 1, workers=-1)
    return np.flatnonzero(d[:, -1] <= radius_m)


def _covariances(points_m: np.ndarray, k: int, radius_m: float = 0.0) -> np.ndarray:
    """``(N, 3, 3)`` neighbourhood covariances (k nearest, or hybrid radius/k when radius > 0)."""
    import open3d as o3d

    pcd = _o3d_cloud(points_m)
    if radius_m > 0:
        param = o3d.geometry.KDTreeSearchParamHybrid(radius=float(radius_m), max_nn=int(k))
    else:
        param = o3d.geometry.KDTreeSearchParamKNN(knn=int(k))
    pcd.estimate_covariances(param)
    return np.asarray(pcd.covariances)


def smooth_points(points_m: np.ndarray, k: int = 20, radius_m: float = 0.0) -> np.ndarray:
    """First-order moving-least-squares smoothing: each point projected onto its local PCA plane.

    Returns:
        ``(N, 3)`` smoothed points (the input when there are fewer than 4 points).
    """
    from scipy.spatial import cKDTree

    p = np.asarray(points_m, dtype=np.float64)
    if len(p) < 4:
        return p.copy()
    k = min(k, len(p))
    _, nn = cKDTree(p).query(p, k=k)
    nbr = p[nn]  # (N, k, 3)
    mean = nbr.mean(axis=1)
    q = nbr - mean[:, None, :]
    cov = np.einsum("nki,nkj->nij", q, q) / k
    _, vecs = np.linalg.eigh(cov)
    n = vecs[:, :, 0]
    off = np.einsum("ni,ni->n", p - mean, n)
    return p - off[:, None] * n


def normals_and_curvature(points_m: np.ndarray, k: int = 30, radius_m: float = 0.0,
                          viewpoint_m=None) -> tuple[np.ndarray, np.ndarray]:
    """Per-point normals and surface variation ``l0 / (l0 + l1 + l2)``.

    Covariances come from Open3D ``estimate_covariances`` over the ``k`` nearest neighbours (or a
    hybrid radius search when ``radius_m > 0``); one batched ``numpy.linalg.eigh`` over the
    ``(N, 3, 3)`` stack gives eigenvalues ``l0 <= l1 <= l2`` and the normal (smallest
    eigenvector).

    Args:
        points_m: ``(N, 3)``.
        k: neighbours (maximum neighbours for the hybrid search).
        radius_m: search radius, 0 for pure k-nearest.
        viewpoint_m: ``(3,)`` point the normals are turned towards (the camera); None turns
            them away from the cloud's centroid.

    Returns:
        ``normals (N, 3)`` unit vectors, ``curvature (N,)`` in ``[0, 1/3]``.
    """
    p = np.asarray(points_m, dtype=np.float64)
    if len(p) == 0:
        return np.zeros((0, 3)), np.zeros(0)
    if len(p) < 3:
        return np.tile([0.0, 0.0, -1.0], (len(p), 1)), np.zeros(len(p))
    cov = _covariances(p, min(k, len(p)), radius_m)
    vals, vecs = np.linalg.eigh(cov)
    vals = np.maximum(vals, 0.0)
    total = vals.sum(axis=1)
    curvature = np.where(total > 0, vals[:, 0] / np.where(total > 0, total, 1.0), 0.0)
    normals = vecs[:, :, 0]
    if viewpoint_m is None:
        towards = p - p.mean(axis=0)
    else:
        towards = np.asarray(viewpoint_m, dtype=np.float64)[None, :] - p
    flip = np.einsum("ni,ni->n", normals, towards) < 0
    normals = np.where(flip[:, None], -normals, normals)
    return normals, curvature


# --------------------------------------------------------------------------------------------
# scene segmentation


@dataclass(frozen=True)
class CloudSegmentConfig:
    """Scene segmentation settings (metres).

    Attributes:
        min_z_m, max_z_m: range crop on camera z. ``max_z_m`` is the cutting-plane paper's
            ``p_z > 1 m`` crop; it adapts to farther scenes (see ``crop_depth_m``).
        crop_depth_m: the crop is ``max(max_z_m, z_near + crop_depth_m)``, ``z_near`` the
            ``crop_near_percentile`` of the cloud's z: a scene whose nearest part is farther
            than the paper's (a higher or farther camera) keeps the same depth of scene behind
            its nearest part (0 = the fixed crop). See :func:`crop_limit_m`.
        crop_near_percentile: percentile of z taken as the scene's nearest part.
        table: ``"auto"`` (use a support plane when one is found, else the cloud is one
            segmented object), ``"require"`` (a scene with a table: no plane -> empty result;
            the footprint-ratio test is skipped, since walls behind a table also stand above it)
            or ``"none"`` (the cloud is one object).
        plane_threshold_m, plane_iterations: RANSAC inlier distance and hypotheses per plane.
        plane_candidates: planes extracted one after the other (each from the points the
            previous ones left) as support candidates.
        table_min_fraction: share of the cropped points a candidate must hold.
        table_area_ratio: in ``auto`` mode a candidate's footprint (occupied cells) must exceed
            that of the points above it by this factor: a table is wider than what stands on
            it, a box face is not.
        footprint_cell_m: cell size of footprints (occupied cells of points projected on the
            plane; sparse far noise occupies few cells, unlike a convex hull).
        max_object_extent_m: a cluster whose extent (1-99 % range along its principal axes)
            exceeds this is not an object (a wall, a cabinet, the floor): it does not count for
            a support candidate, it is not planned, and without a plane a cloud this large is
            not planned.
        dominant_fraction: a cluster holding more than this share of the cropped cloud is not
            planned (one blob: the scene was not separated) and a warning says so.
        min_height_m, max_height_m: kept points lie this far above the plane.
        cluster_tolerance_m: Euclidean clustering distance.
        cluster_voxel_m: clustering runs on voxel centroids of this size.
        split_tolerance_factor, split_min_share: objects touching each other are split where
            the cloud allows (:func:`split_touching`; factor 0 = off).
        min_cluster_points, max_cluster_points: cluster size limits (tiny clusters dropped).
        outlier_radius_m, outlier_min_neighbors: radius outlier removal per cluster
            (``min_neighbors = 0`` disables it).
        smooth: project each cluster's points onto local planes (MLS-like) before planning
            (applied by the planners to each cluster; :func:`smooth_points`).
        seed: the seed of every random step of the segmentation (RANSAC samples and subsets).
        table_model: ``"plane"`` (heights above the RANSAC plane) or ``"quadric"``: heights
            above a quadratic surface fitted, robustly, around the plane (for a table that is
            not quite flat in the cloud, e.g. Cornell's derived depth without a calibration;
            see datasets/CAMERA.md).
        quadric_bands_m: the shrinking bands of the quadric's trimmed least-squares passes.
        ground_cell_m: with the quadric, also remove the table's local offset on cells of this
            size (:func:`local_ground`; 0 = off).

    The defaults of the support tests (``table_min_fraction``, ``table_area_ratio``,
    ``footprint_cell_m``, ``max_object_extent_m``, ``dominant_fraction``) were set on the
    synthetic scenes of the tests (a table with a far wall and floor beyond its edge, sparse
    far noise, a cluster filling the cloud) and checked on the shared real clouds.
    """

    min_z_m: float = num(0.05, 0.0, 100.0)
    max_z_m: float = num(1.0, 0.0, 100.0)
    crop_depth_m: float = num(0.6, 0.0, 100.0)
    crop_near_percentile: float = num(1.0, 0.0, 100.0)
    table: str = "auto"
    plane_threshold_m: float = num(0.008, 0.0001, 1.0)
    plane_iterations: int = num(300, 1, 100_000)
    plane_candidates: int = num(4, 1, 50)
    table_min_fraction: float = num(0.10, 0.0, 1.0)
    table_area_ratio: float = num(2.0, 0.0, 1000.0)
    footprint_cell_m: float = num(0.02, 0.001, 1.0)
    max_object_extent_m: float = num(0.6, 0.001, 100.0)
    dominant_fraction: float = num(0.5, 0.0, 1.0)
    min_height_m: float = num(0.008, 0.0, 10.0)
    max_height_m: float = num(0.6, 0.0, 100.0)
    cluster_tolerance_m: float = num(0.015, 0.0001, 1.0)
    cluster_voxel_m: float = num(0.004, 0.0, 1.0)
    split_tolerance_factor: float = num(0.5, 0.0, 1.0)
    split_min_share: float = num(0.25, 0.0, 1.0)
    min_cluster_points: int = num(50, 1, None)
    max_cluster_points: int = num(2_000_000, 1, None)
    outlier_radius_m: float = num(0.01, 0.0, 1.0)
    outlier_min_neighbors: int = num(3, 0, 10000)
    smooth: bool = False
    seed: int = num(0, 0, None)
    table_model: str = "plane"
    quadric_bands_m: tuple[float, ...] = num((0.05, 0.02, 0.01), 0.0001, 10.0)
    ground_cell_m: float = num(0.0, 0.0, 10.0)


@dataclass(frozen=True)
class Segmentation:
    """Result of :func:`segment_cloud`.

    Attributes:
        clusters: index arrays into the input points, one per object, largest first.
        plane: ``(4,)`` table plane with its normal towards the camera (up), or None.
        up: ``(3,)`` unit "up" direction (the plane normal, else ``-y`` of the camera).
        reason: why ``clusters`` is empty, else None.
        n_valid: points left after the range crop.
        warnings: what the caller should tell the user (no support plane in a scene, one
            cluster holding most of the cloud); each is one line.
        info: how the segmentation went: ``max_z_m`` (the crop used), ``support`` (``plane``,
            ``none`` or ``off``), ``candidates`` (per plane tried: inlier share, why it was
            rejected or its score), ``skipped`` (clusters not planned, with the reason).
    """

    clusters: list[np.ndarray]
    plane: np.ndarray | None
    up: np.ndarray
    reason: str | None = None
    n_valid: int = 0
    warnings: tuple[str, ...] = ()
    info: dict = field(default_factory=dict)


CAMERA_UP = np.array([0.0, -1.0, 0.0])  # camera y points down


def plane_basis(normal) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors ``(a, b)`` spanning the plane with unit ``normal`` (3,), ``b = n x a``."""
    n = np.asarray(normal, dtype=np.float64)
    a = np.cross(n, [1.0, 0.0, 0.0])
    if np.linalg.norm(a) < 0.1:
        a = np.cross(n, [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    return a, np.cross(n, a)


def crop_limit_m(points_m: np.ndarray, cfg: CloudSegmentConfig) -> float:
    """The range crop's far limit: ``max(max_z_m, z_near + crop_depth_m)`` (see CloudSegmentConfig).

    ``z_near`` is the ``crop_near_percentile`` of the z of the finite points beyond ``min_z_m``.
    """
    if cfg.crop_depth_m <= 0:
        return float(cfg.max_z_m)
    z = np.asarray(points_m)[:, 2]
    with np.errstate(invalid="ignore"):
        z = z[np.isfinite(z) & (z > cfg.min_z_m)]
    if len(z) == 0:
        return float(cfg.max_z_m)
    return float(max(cfg.max_z_m, np.percentile(z, cfg.crop_near_percentile) + cfg.crop_depth_m))


def extent_m(points_m: np.ndarray) -> float:
    """A cloud's size: the largest 1-99 % range of its points along its principal axes (m)."""
    if len(points_m) < 3:
        return 0.0
    sub = points_m[:: max(1, len(points_m) // 20000)]
    c, _, axes = pca(sub)
    proj = (sub - c) @ axes
    lo, hi = np.percentile(proj, [1.0, 99.0], axis=0)
    return float(np.max(hi - lo))


@dataclass(frozen=True)
class Footprint:
    """Occupied cells of points projected on a plane.

    Attributes:
        basis: ``(2, 3)`` the plane's in-plane unit axes.
        origin: ``(2,)`` plane coordinates (m) of the grid's corner.
        cell_m: cell size.
        occupied: ``(U, V)`` bool: cells holding at least ``min_points`` points, closed by one
            cell (a cell between occupied ones counts).
        filled: ``occupied`` with its holes filled (what an object standing on it hides).
    """

    basis: np.ndarray
    origin: np.ndarray
    cell_m: float
    occupied: np.ndarray
    filled: np.ndarray

    @property
    def area_m2(self) -> float:
        """Area of the occupied cells."""
        return float(np.count_nonzero(self.occupied)) * self.cell_m ** 2

    def contains(self, points_m: np.ndarray) -> np.ndarray:
        """``(N,)`` bool: the points' projections fall in a filled cell."""
        iu, iv = _cells(points_m, self.basis, self.origin, self.cell_m)
        ok = (iu >= 0) & (iv >= 0) & (iu < self.filled.shape[0]) & (iv < self.filled.shape[1])
        out = np.zeros(len(iu), bool)
        out[ok] = self.filled[iu[ok], iv[ok]]
        return out


def _cells(points_m, basis, origin, cell_m) -> tuple[np.ndarray, np.ndarray]:
    uv = np.asarray(points_m) @ basis.T
    ij = np.floor((uv - origin) / cell_m).astype(np.int64)
    return ij[:, 0], ij[:, 1]


def plane_footprint(points_m: np.ndarray, plane, cell_m: float, min_points: int = 2,
                    max_cells: int = 4_000_000) -> Footprint:
    """The :class:`Footprint` of ``(N, 3)`` points on ``plane`` (cells of ``cell_m``)."""
    from scipy import ndimage

    plane = np.asarray(plane, dtype=np.float64)
    basis = np.stack(plane_basis(plane[:3]))
    p = np.asarray(points_m, dtype=np.float64)
    if len(p) == 0:
        empty = np.zeros((1, 1), bool)
        return Footprint(basis, np.zeros(2), cell_m, empty, empty)
    uv = p @ basis.T
    origin = uv.min(axis=0) - cell_m
    iu, iv = _cells(p, basis, origin, cell_m)
    shape = (int(iu.max()) + 2, int(iv.max()) + 2)
    if shape[0] * shape[1] > max_cells:  # a plane kilometres wide: coarser cells
        return plane_footprint(points_m, plane, cell_m * 2.0, min_points, max_cells)
    counts = np.bincount(iu * shape[1] + iv, minlength=shape[0] * shape[1]).reshape(shape)
    occ = counts >= min_points
    occ = ndimage.binary_closing(occ, structure=np.ones((3, 3), bool), border_value=0) | occ
    filled = ndimage.binary_fill_holes(occ)
    return Footprint(basis, origin, cell_m, occ, filled)


def _compact_support_points(above_m: np.ndarray, plane, cfg: CloudSegmentConfig) -> int:
    """How many of the points above a plane form compact (object-sized) groups on it.

    The points are projected on the plane's footprint grid; 8-connected groups of occupied
    cells no longer than ``max_object_extent_m`` count (a wall seen over a floor is one long
    group; a mug and a box on a table are two small ones).
    """
    from scipy import ndimage

    if len(above_m) == 0:
        return 0
    fp = plane_footprint(above_m, plane, cfg.footprint_cell_m, min_points=1)
    labels, n = ndimage.label(fp.occupied, structure=np.ones((3, 3), bool))
    if n == 0:
        return 0
    iu, iv = _cells(above_m, fp.basis, fp.origin, fp.cell_m)
    lab = labels[iu, iv]
    total = 0
    for k, sl in enumerate(ndimage.find_objects(labels), start=1):
        if sl is None:
            continue
        size_m = max(sl[0].stop - sl[0].start, sl[1].stop - sl[1].start) * fp.cell_m
        if size_m <= cfg.max_object_extent_m:
            total += int(np.count_nonzero(lab == k))
    return total


def support_candidates(points_m: np.ndarray, cfg: CloudSegmentConfig, viewpoint_m
                       ) -> list[tuple[np.ndarray, np.ndarray]]:
    """Up to ``plane_candidates`` RANSAC planes, each found on the points the previous ones
    left: ``[(plane (4,) normal towards the viewpoint, inliers (K,) rows of points_m)]``.

    Planes holding fewer than ``table_min_fraction`` of the points end the search.
    """
    out = []
    remaining = np.arange(len(points_m))
    min_inliers = max(3, int(cfg.table_min_fraction * len(points_m)))
    for k in range(max(1, cfg.plane_candidates)):
        if len(remaining) < min_inliers:
            break
        fit = fit_plane_ransac(points_m[remaining], cfg.plane_threshold_m, cfg.plane_iterations,
                               cfg.seed + k)
        if fit is None:
            break
        plane = orient_plane_towards(fit[0], viewpoint_m)
        inl = np.flatnonzero(np.abs(plane_distances(points_m, plane)) <= cfg.plane_threshold_m)
        if len(inl) < min_inliers:
            break
        out.append((plane, inl))
        left = np.ones(len(points_m), bool)
        left[inl] = False
        remaining = remaining[left[remaining]]
    return out


def _through_plane(points_m: np.ndarray, plane: np.ndarray, viewpoint_m) -> np.ndarray:
    """``(N, 3)`` where the lines of sight from ``viewpoint_m`` to the points cross ``plane``
    (NaN for lines parallel to it)."""
    v = np.asarray(viewpoint_m, dtype=np.float64)
    dirs = points_m - v
    den = dirs @ plane[:3]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -(float(v @ plane[:3]) + plane[3]) / den
    return v + np.where(np.abs(den) > 1e-12, t, np.nan)[:, None] * dirs


def judge_support(points_m: np.ndarray, plane: np.ndarray, inliers: np.ndarray,
                  cfg: CloudSegmentConfig, viewpoint_m=(0.0, 0.0, 0.0)) -> dict:
    """Whether a plane supports the rest of the cloud, and how well.

    Tests (on the points that are not inliers, heights measured along the plane's normal):

    * something stands on it: at least ``min_cluster_points`` points above it;
    * the rest is not behind it: inside the plane's own footprint (filled occupied cells),
      fewer points lie below it than above it. A box face has the box behind it; a table has
      the floor and walls beyond its edge below it, but outside its footprint;
    * it is opaque: at most 5 % as many points as it holds lie far (3 thresholds, at least
      3 cm) below it on lines of sight crossing its footprint (a plane slicing a ball is not);
    * in ``auto`` mode, its footprint is ``table_area_ratio`` times that of the points above;
    * score: the points above it that form compact groups (:func:`_compact_support_points`).

    Returns:
        ``{"fraction", "ok", "reason" (when not ok), "score", "n_above", "n_below"}``.
    """
    rest = np.ones(len(points_m), bool)
    rest[inliers] = False
    r = points_m[rest]
    d = plane_distances(r, plane)
    above_mask = (d > cfg.min_height_m) & (d < cfg.max_height_m)
    above = r[above_mask]
    rep = {"fraction": round(len(inliers) / max(len(points_m), 1), 4), "n_above": int(len(above))}
    if len(above) < cfg.min_cluster_points:
        return {**rep, "ok": False, "reason": "nothing stands on it", "score": 0}
    fp = plane_footprint(points_m[inliers], plane, cfg.footprint_cell_m)
    below = r[(d < -cfg.min_height_m) & (d > -cfg.max_height_m)]
    n_below = int(np.count_nonzero(fp.contains(below))) if len(below) else 0
    rep["n_below"] = n_below
    if n_below > len(above):
        return {**rep, "ok": False, "reason": "the rest lies behind it (a face of an object)", "score": 0}
    # a support is opaque: nothing far behind it can be seen through its footprint
    deep = r[d < -max(3.0 * cfg.plane_threshold_m, 0.03)]
    n_through = int(np.count_nonzero(fp.contains(_through_plane(deep, plane, viewpoint_m)))) if len(deep) else 0
    rep["n_seen_through"] = n_through
    if n_through > 0.05 * len(inliers):
        return {**rep, "ok": False, "reason": "points are seen through it (not opaque: a slice of an object)",
                "score": 0}
    if cfg.table == "auto":
        ratio = fp.area_m2 / max(plane_footprint(above, plane, cfg.footprint_cell_m).area_m2, 1e-12)
        rep["footprint_ratio"] = round(ratio, 3)
        if ratio < cfg.table_area_ratio:
            return {**rep, "ok": False, "reason": "not wider than what stands on it", "score": 0}
    return {**rep, "ok": True, "score": _compact_support_points(above, plane, cfg)}


def object_up(points_m: np.ndarray, max_angle_deg: float = 45.0) -> np.ndarray:
    """"Up" for a cloud without a table: the principal axis nearest the camera's ``-y`` (objects
    stand with an axis vertical) when within ``max_angle_deg`` of it, else ``-y``."""
    if len(points_m) < 3:
        return CAMERA_UP.copy()
    _, _, axes = pca(np.asarray(points_m, dtype=np.float64))
    dots = axes.T @ CAMERA_UP
    k = int(np.argmax(np.abs(dots)))
    if abs(dots[k]) < math.cos(math.radians(max_angle_deg)):
        return CAMERA_UP.copy()
    return axes[:, k] * np.sign(dots[k])


def quadric_heights(points_m: np.ndarray, plane: np.ndarray, bands_m=(0.05, 0.02, 0.01),
                    max_fit_points: int = 20000, ground_cell_m: float = 0.0) -> np.ndarray:
    """Heights ``(N,)`` above a quadratic surface ``h = f(u, v)`` fitted near ``plane``.

    ``(u, v)`` are coordinates in the plane, ``h`` the signed distance to it. Each pass fits the
    6 coefficients by least squares to the points within the band of the previous surface
    (objects and walls stand out of the band and drop out). With ``ground_cell_m > 0`` the
    remaining local offset of the table (:func:`local_ground`) is removed too.
    """
    n = plane[:3]
    a, b = plane_basis(n)
    c = points_m.mean(axis=0)
    q = points_m - c
    u, v = q @ a, q @ b
    h = plane_distances(points_m, plane)
    if not bands_m:
        return h
    A = np.column_stack([np.ones_like(u), u, v, u * u, u * v, v * v])
    resid = h
    for band in bands_m:
        sel = np.flatnonzero(np.abs(resid) <= band)
        if len(sel) < 6:
            break
        sel = sel[:: max(1, len(sel) // max_fit_points)]
        coef, *_ = np.linalg.lstsq(A[sel], h[sel], rcond=None)
        resid = h - A @ coef
    if ground_cell_m > 0:
        resid = resid - local_ground(resid, u, v, ground_cell_m)
    return resid


def local_ground(heights_m: np.ndarray, u_m: np.ndarray, v_m: np.ndarray, cell_m: float,
                 window: int = 5, percentile: float = 30.0, band_m: float = 0.02) -> np.ndarray:
    """Per-point ground level ``(N,)``: a low percentile of the heights of nearby table points.

    Points within ``band_m`` of height 0 are binned into ``cell_m`` cells of the plane
    coordinates ``(u, v)``; each cell takes the ``percentile`` of its heights, then the median
    over a ``window x window`` neighbourhood (objects smaller than the window barely move it).
    """
    from scipy.ndimage import median_filter

    sel = np.abs(heights_m) <= band_m
    if np.count_nonzero(sel) < 10:
        return np.zeros_like(heights_m)
    iu = np.floor((u_m - u_m.min()) / cell_m).astype(np.int64)
    iv = np.floor((v_m - v_m.min()) / cell_m).astype(np.int64)
    nu, nv = int(iu.max()) + 1, int(iv.max()) + 1
    cell = iu * nv + iv
    cs, hs = cell[sel], heights_m[sel]
    order = np.lexsort((hs, cs))
    cs, hs = cs[order], hs[order]
    starts = np.flatnonzero(np.r_[True, cs[1:] != cs[:-1]])
    counts = np.diff(np.r_[starts, len(cs)])
    grid = np.full(nu * nv, np.nan)
    grid[cs[starts]] = hs[starts + np.floor(counts * percentile / 100.0).astype(np.int64).clip(0, counts - 1)]
    grid = grid.reshape(nu, nv)
    grid = np.where(np.isfinite(grid), grid, 0.0)  # cells without table points: no offset
    smooth = median_filter(grid, size=window, mode="nearest").reshape(-1)
    return smooth[cell]


def _object_clusters(q: np.ndarray, keep: np.ndarray, cfg: CloudSegmentConfig) -> list[np.ndarray]:
    """Clusters of ``q[keep]`` after size limits and radius outlier removal (rows of ``q``)."""
    out = []
    for c in cluster_points(q[keep], cfg.cluster_tolerance_m, cfg.min_cluster_points, cfg.cluster_voxel_m):
        if len(c) > cfg.max_cluster_points:
            continue
        idx = keep[c]
        inl = remove_radius_outliers(q[idx], cfg.outlier_radius_m, cfg.outlier_min_neighbors)
        if len(inl) >= cfg.min_cluster_points:
            out += [idx[inl][part] for part in split_touching(q[idx[inl]], cfg)]
    out.sort(key=len, reverse=True)
    return out


def split_touching(points_m: np.ndarray, cfg: CloudSegmentConfig) -> list[np.ndarray]:
    """One cluster's objects: split when it falls apart at a finer clustering distance.

    Objects standing closer than ``cluster_tolerance_m`` form one cluster; re-clustered at
    ``split_tolerance_factor`` times that distance, the cluster is split when at least two
    parts hold ``split_min_share`` of its points each (a small piece, a handle's shadowed end,
    joins the nearest part; a cluster without such parts stays one object).

    Returns:
        Index arrays into ``points_m`` (one covering all of it when not split).
    """
    from scipy.spatial import cKDTree

    whole = [np.arange(len(points_m))]
    if cfg.split_tolerance_factor <= 0 or len(points_m) < 2 * cfg.min_cluster_points:
        return whole
    tol = cfg.cluster_tolerance_m * cfg.split_tolerance_factor
    parts = cluster_points(points_m, tol, 1, min(cfg.cluster_voxel_m, tol / 3.0))
    big = [p for p in parts if len(p) >= max(cfg.split_min_share * len(points_m), cfg.min_cluster_points)]
    if len(big) < 2:
        return whole
    label = np.full(len(points_m), -1, np.int64)
    for k, p in enumerate(big):
        label[p] = k
    rest = np.flatnonzero(label < 0)
    if len(rest):
        owners = np.concatenate([np.full(len(p), k) for k, p in enumerate(big)])
        _, nn = cKDTree(points_m[np.concatenate(big)]).query(points_m[rest])
        label[rest] = owners[nn]
    return [np.flatnonzero(label == k) for k in range(len(big))]


def segment_cloud(points_m: np.ndarray, cfg: CloudSegmentConfig | None = None,
                  viewpoint_m=(0.0, 0.0, 0.0)) -> Segmentation:
    """Split a scene into object clusters standing on a support plane.

    Steps: the range crop (:func:`crop_limit_m`); up to ``plane_candidates`` RANSAC planes
    (:func:`support_candidates`), each judged by :func:`judge_support`, the best-scoring
    support kept; the points above it clustered; clusters holding more than
    ``dominant_fraction`` of the cloud are set aside with a warning. Without a support plane
    (``auto``) the cloud is one segmented object when it is object-sized
    (``max_object_extent_m``), else nothing is planned and a warning says why.

    Args:
        points_m: ``(N, 3)`` points (NaN rows allowed, e.g. a flattened organized cloud).
        cfg: settings.
        viewpoint_m: the camera centre; the plane normal is turned towards it.

    Returns:
        A :class:`Segmentation`; indices refer to rows of ``points_m``. Never raises on bad
        clouds: an empty ``clusters`` list carries the ``reason``.
    """
    cfg = cfg or CloudSegmentConfig()
    if cfg.table not in ("auto", "require", "none"):
        raise UserError(f"cloud_segment.table must be auto, require or none, got {cfg.table!r}")
    if cfg.table_model not in ("plane", "quadric"):
        raise UserError(f"cloud_segment.table_model must be plane or quadric, got {cfg.table_model!r}")
    p = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
    finite = np.flatnonzero(np.all(np.isfinite(p), axis=1))
    info: dict = {"seed": int(cfg.seed)}
    if cfg.table == "none":
        valid = finite
    else:
        max_z = crop_limit_m(p[finite], cfg)
        info["max_z_m"] = round(max_z, 4)
        valid = np.flatnonzero(crop_range(p, cfg.min_z_m, max_z))
        if len(valid) == 0 and cfg.table == "auto":
            # an object-frame cloud (e.g. centred on the object): no camera range to crop
            valid = finite
            info["max_z_m"] = None
    if len(valid) == 0:
        return Segmentation([], None, CAMERA_UP, "no finite points in range", 0, info=info)
    q = p[valid]
    plane = None
    keep = np.arange(len(q))
    warnings: list[str] = []
    if cfg.table != "none":
        best = None
        info["candidates"] = []
        cands = support_candidates(q, cfg, viewpoint_m)
        reps = [judge_support(q, cand, inl, cfg, viewpoint_m) for cand, inl in cands]
        for (cand, inl), rep in zip(cands, reps):
            info["candidates"].append({"plane": [round(float(v), 5) for v in cand], **rep})
            if rep["ok"] and (best is None or (rep["score"], len(inl)) > (best[2]["score"], len(best[1]))):
                best = (cand, inl, rep)
        if best is None:  # an empty table: a wide plane holding most of the scene, bare
            best = next(((c, i, r) for (c, i), r in zip(cands, reps)
                         if r["reason"] == "nothing stands on it" and len(i) >= 0.5 * len(q)
                         and extent_m(q[i]) > cfg.max_object_extent_m), None)
        if best is not None:
            plane = best[0]
            d_all = plane_distances(q, plane) if cfg.table_model == "plane" else \
                quadric_heights(q, plane, cfg.quadric_bands_m, ground_cell_m=cfg.ground_cell_m)
            keep = np.flatnonzero((d_all > cfg.min_height_m) & (d_all < cfg.max_height_m))
        elif cfg.table == "require":
            info["support"] = "none"
            return Segmentation([], None, CAMERA_UP, "no table plane found", len(valid),
                                ("no support plane found: nothing planned",), info)
    info["support"] = "off" if cfg.table == "none" else ("plane" if plane is not None else "none")
    up = plane[:3].copy() if plane is not None else object_up(q)
    if len(keep) < cfg.min_cluster_points:
        return Segmentation([], plane, up, f"only {len(keep)} points above the table", len(valid),
                            tuple(warnings), info)
    clusters = _object_clusters(q, keep, cfg)
    out, skipped = [], []
    for c in clusters:
        share = len(c) / len(q)
        size = extent_m(q[c])
        if plane is None and cfg.table == "auto" and size > cfg.max_object_extent_m:
            why = (f"no support plane found and the cloud is {size:.2f} m across (more than "
                   f"{cfg.max_object_extent_m:g} m): not one object, not planned")
        elif plane is not None and share > cfg.dominant_fraction:
            why = (f"one cluster holds {100 * share:.0f} % of the cloud ({size:.2f} m across): "
                   f"the scene was not separated into objects, not planned")
        elif plane is not None and size > cfg.max_object_extent_m:
            # background standing on or behind the support (a wall, a cabinet): not an object
            skipped.append({"n_points": int(len(c)), "extent_m": round(size, 4),
                            "reason": f"{size:.2f} m across, larger than an object: not planned"})
            continue
        else:
            out.append(valid[c])
            continue
        skipped.append({"n_points": int(len(c)), "extent_m": round(size, 4), "reason": why})
        warnings.append(why)
    info["skipped"] = skipped
    if plane is None and cfg.table == "auto" and out:
        info["note"] = "no support plane: the cloud is planned as one segmented object"
    reason = None if out else (skipped[0]["reason"] if skipped else
                               f"no cluster of at least {cfg.min_cluster_points} points")
    return Segmentation(out, plane, up / np.linalg.norm(up), reason, len(valid), tuple(warnings), info)
