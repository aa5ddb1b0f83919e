"""Decoding a grasp network's maps into ranked grasps: the toolkit's profile and the reference's.

Both profiles read raw ``(4, S, S)`` maps (:data:`~toolkit.models.grasp_network.network.MAP_NAMES`)
and return :class:`~toolkit.geometry.Grasp2D` in input pixels, best first, jaw size (``height``)
= **half the opening width** (the reference implementation's rule).

**Width scale.** The width map is an opening divided by a scale: ``width_scale_px`` multiplies it
back. The toolkit's runs train and decode with the same ``max_width_px`` (150). The published
GR-ConvNet trained its width targets as ``clip(length, 0, 112) / 112`` but its inference
multiplies by **150**: ``width_scale_px`` defaults to that 150 for imported weights, so the
authors' results reproduce exactly (every grasp ~1.34x too long); ``width_scale_px: 112`` (the
training scale, recorded in the imported run's ``model.json`` as ``train_width_scale_px``) is the
one-option fix.

``profile: toolkit``: quality, cos and sin maps Gaussian-smoothed (``quality_sigma_px``), width
with ``width_sigma_px``; peaks by :func:`find_peaks` (max-filter NMS within
``min_distance_px``, plateau resolution, optional threshold); angle ``0.5 atan2(sin, cos)`` at
the peak; peak pixel ``(col, row)`` -> centre ``(col + 0.5, row + 0.5)`` (toolkit pixel centres).

``profile: reference`` (:func:`decode_reference`, the authors' post-processing as measured):
float32 maps; angle map ``atan2(sin, cos) / 2`` on the raw maps, then Gaussian smoothing (mode
nearest, truncate 4) with sigma 2 on quality and on the angle map in radians (no wrap handling),
sigma 1 on ``width * width_scale_px``; a peak is a pixel equal to the maximum of its
``(2 d + 1)^2`` neighbourhood (``d = min_distance_px``, 20), above ``peak_threshold`` (0.2,
exclusive), at least ``d`` px from the border, highest first (ties in raster order), each further
peak more than ``d`` px (Chebyshev) from those taken (scikit-image ``peak_local_max`` semantics,
re-implemented here with scipy); a map whose every pixel is its neighbourhood maximum has no
peak. The peak index ``(row, col)`` is the grasp centre ``x = col, y = row`` **without** the half
pixel: the reference treats array indices as coordinates, the frame the Cornell labels are read
in, so its verdicts reproduce. Its angle is in ``(row, col)`` convention, i.e. minus the
toolkit's pixel angle.

numpy + scipy only (shared by the PyTorch and ONNX predictors).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from toolkit.geometry import Grasp2D, wrap_angle
from toolkit.models.grasp_network.network import MAP_NAMES

__all__ = ["DecodeConfig", "PROFILES", "REFERENCE_DECODE", "decode_maps", "decode_reference",
           "smooth_maps", "find_peaks", "reference_peaks", "reference_smooth"]

#: Decoding profiles.
PROFILES = ("toolkit", "reference")

#: Jaw size of a decoded grasp as a fraction of its opening width (reference rule).
JAW_SIZE_FRACTION = 0.5


@dataclass(frozen=True)
class DecodeConfig:
    """Map decoding settings (see the module docstring).

    Attributes:
        profile: ``toolkit`` or ``reference``.
        width_scale_px: opening width (input px) that the width map's 1.0 stands for. The
            reference decodes with 150 although it trained with 112 (module docstring).
        quality_sigma_px: Gaussian sigma on the quality map (toolkit: also cos and sin;
            reference: also the angle map); 0 = none.
        width_sigma_px: Gaussian sigma on the width map (0 = none).
        min_distance_px: peak neighbourhood radius / minimum distance between peaks (input px);
            reference: also the excluded border.
        peak_threshold: reference profile: minimum peak quality (exclusive).
    """

    profile: str = "toolkit"
    width_scale_px: float = 150.0
    quality_sigma_px: float = 2.0
    width_sigma_px: float = 1.0
    min_distance_px: int = 10
    peak_threshold: float = 0.2

    def __post_init__(self) -> None:
        if self.profile not in PROFILES:
            raise ValueError(f"decode profile must be one of {', '.join(PROFILES)}, got {self.profile!r}")
        if self.width_scale_px <= 0:
            raise ValueError(f"width_scale_px must be > 0, got {self.width_scale_px}")

    @classmethod
    def from_meta(cls, meta: dict) -> DecodeConfig:
        """From a ``model.json`` ``decode`` mapping (bundles before the rename wrote ``max_width_px``)."""
        d = dict(meta)
        if "max_width_px" in d:
            d.setdefault("width_scale_px", d.pop("max_width_px"))
        return cls(**d)


#: The reference post-processing (GR-ConvNet ``post_process_output`` + ``detect_grasps``).
REFERENCE_DECODE = DecodeConfig(profile="reference", width_scale_px=150.0, quality_sigma_px=2.0,
                                width_sigma_px=1.0, min_distance_px=20, peak_threshold=0.2)


# --------------------------------------------------------------------------------------------
# toolkit profile


def smooth_maps(maps: np.ndarray, decode: DecodeConfig) -> np.ndarray:
    """Gaussian-smooth one image's maps.

    Args:
        maps: ``(4, H, W)`` float in :data:`MAP_NAMES` order.
        decode: sigmas.

    Returns:
        ``(4, H, W)`` float64 smoothed copy.
    """
    from scipy.ndimage import gaussian_filter

    m = np.asarray(maps, dtype=np.float64)
    if m.ndim != 3 or m.shape[0] != len(MAP_NAMES):
        raise ValueError(f"maps must have shape (4, H, W), got {m.shape}")
    out = m.copy()
    if decode.quality_sigma_px > 0:
        for i in range(3):
            out[i] = gaussian_filter(m[i], decode.quality_sigma_px, mode="nearest")
    if decode.width_sigma_px > 0:
        out[3] = gaussian_filter(m[3], decode.width_sigma_px, mode="nearest")
    return out


def _greedy_peaks(q: np.ndarray, candidates: np.ndarray, d: int, top_k: int) -> np.ndarray:
    """Candidates ``(H, W)`` bool of ``q`` taken best first (ties in raster order), each more
    than ``d`` px (Chebyshev) from those already taken, at most ``top_k``: ``(K, 2)`` row, col."""
    rows, cols = np.nonzero(candidates)
    order = np.argsort(-q[rows, cols], kind="stable")
    taken: list[tuple[int, int]] = []
    for r, c in zip(rows[order].tolist(), cols[order].tolist()):
        if len(taken) >= top_k:
            break
        if all(max(abs(r - tr), abs(c - tc)) > d for tr, tc in taken):
            taken.append((r, c))
    return np.asarray(taken, dtype=np.int64).reshape(-1, 2)


def find_peaks(quality: np.ndarray, min_distance_px: int, threshold: float | None, top_k: int,
               mask: np.ndarray | None = None) -> np.ndarray:
    """Local maxima of a quality map, best first.

    A pixel is a candidate when it equals the maximum of its ``(2d+1)^2`` neighbourhood, that
    neighbourhood is not flat (its minimum is lower) and it exceeds ``threshold`` (strictly;
    None = no threshold); candidates are then taken greedily by value (ties in raster order),
    dropping any within ``min_distance_px`` (Chebyshev) of one already taken. Without a
    threshold a map with no such candidate (a constant map) yields its first global maximum.

    Args:
        quality: ``(H, W)`` float.
        min_distance_px: suppression radius ``d`` (>= 0).
        threshold: minimum value (exclusive), or None.
        top_k: maximum number of peaks.
        mask: optional ``(H, W)`` bool; peaks only where True (e.g. inside the image, not in
            letterbox padding).

    Returns:
        ``(K, 2)`` int64 ``(row, col)``, ``K <= top_k``.
    """
    from scipy.ndimage import maximum_filter, minimum_filter

    q = np.asarray(quality, dtype=np.float64)
    d = max(int(min_distance_px), 0)
    size = 2 * d + 1
    is_max = (q >= maximum_filter(q, size=size, mode="nearest")) & (q > minimum_filter(q, size=size, mode="nearest"))
    allowed = np.ones(q.shape, bool) if mask is None else np.asarray(mask, bool)
    is_max &= allowed
    if threshold is not None:
        is_max &= q > threshold
    elif not is_max.any() and allowed.any() and top_k > 0:
        is_max.flat[int(np.argmax(np.where(allowed, q, -np.inf)))] = True
    return _greedy_peaks(q, is_max, d, top_k)


def decode_maps(maps: np.ndarray, decode: DecodeConfig | None = None, conf: float | None = None,
                top_k: int = 5, smoothed: bool = False, mask: np.ndarray | None = None) -> list[Grasp2D]:
    """Ranked grasps in input pixels from one image's raw maps (``decode.profile`` decides how;
    the ``reference`` profile is :func:`decode_reference`).

    Args:
        maps: ``(4, H, W)`` in :data:`MAP_NAMES` order (width normalised by the training scale).
        decode: decoding settings (defaults if None).
        conf: minimum smoothed quality (exclusive); None keeps every peak.
        top_k: maximum number of grasps.
        smoothed: the maps are already smoothed (skip :func:`smooth_maps`; toolkit profile).
        mask: optional ``(H, W)`` bool where grasp centres may lie (see :func:`find_peaks`).

    Returns:
        Grasp2D list, best first; ``score`` = smoothed quality at the peak, jaw size (``height``)
        = half the opening width.
    """
    decode = decode or DecodeConfig()
    if decode.profile == "reference":
        return decode_reference(maps, decode, conf, top_k, mask)
    m = np.asarray(maps, dtype=np.float64) if smoothed else smooth_maps(maps, decode)
    peaks = find_peaks(m[0], decode.min_distance_px, conf, top_k, mask)
    grasps = []
    for r, c in peaks.tolist():
        angle = wrap_angle(0.5 * math.atan2(m[2, r, c], m[1, r, c]))
        width_px = max(float(m[3, r, c]), 0.0) * decode.width_scale_px
        grasps.append(Grasp2D(c + 0.5, r + 0.5, angle, width_px, JAW_SIZE_FRACTION * width_px, float(m[0, r, c])))
    return grasps


# --------------------------------------------------------------------------------------------
# reference profile


def _gaussian32(img: np.ndarray, sigma: float) -> np.ndarray:
    """scikit-image ``gaussian(img, sigma, preserve_range=True)`` on float32: scipy's filter with
    mode nearest, truncate 4, float32 output."""
    from scipy.ndimage import gaussian_filter

    if sigma <= 0:
        return img
    return gaussian_filter(img, sigma, output=np.float32, mode="nearest", truncate=4.0)


def reference_smooth(maps: np.ndarray, decode: DecodeConfig = REFERENCE_DECODE):
    """The reference post-processing of one image's raw maps.

    Args:
        maps: ``(4, H, W)`` raw maps (quality, cos, sin, width / training scale).
        decode: sigmas and ``width_scale_px``.

    Returns:
        ``(quality, angle_rad, width_px)``, each ``(H, W)`` float32; the angle in the reference's
        ``(row, col)`` convention (minus the toolkit's pixel angle), smoothed without wrap handling.
    """
    m = np.asarray(maps, dtype=np.float32)
    if m.ndim != 3 or m.shape[0] != len(MAP_NAMES):
        raise ValueError(f"maps must have shape (4, H, W), got {m.shape}")
    angle = (np.arctan2(m[2], m[1]) / np.float32(2.0)).astype(np.float32)
    width = (m[3] * np.float32(decode.width_scale_px)).astype(np.float32)
    return (_gaussian32(m[0], decode.quality_sigma_px), _gaussian32(angle, decode.quality_sigma_px),
            _gaussian32(width, decode.width_sigma_px))


def reference_peaks(quality: np.ndarray, min_distance_px: int, threshold: float, top_k: int,
                    mask: np.ndarray | None = None) -> np.ndarray:
    """scikit-image ``peak_local_max(q, min_distance=d, threshold_abs=t, num_peaks=k)`` (default
    ``exclude_border``), re-implemented (see the module docstring).

    Args:
        quality: ``(H, W)``.
        min_distance_px: ``d``.
        threshold: ``t`` (exclusive).
        top_k: ``k``.
        mask: optional ``(H, W)`` bool; peaks only where True.

    Returns:
        ``(K, 2)`` int64 ``(row, col)``, best first.
    """
    from scipy.ndimage import maximum_filter

    q = np.asarray(quality)
    d = max(int(min_distance_px), 0)
    is_max = q == maximum_filter(q, size=2 * d + 1, mode="nearest")
    if is_max.all():
        return np.zeros((0, 2), dtype=np.int64)
    is_max &= q > threshold
    if d:
        is_max[:d] = is_max[-d:] = False
        is_max[:, :d] = is_max[:, -d:] = False
    if mask is not None:
        is_max &= np.asarray(mask, bool)
    return _greedy_peaks(q, is_max, d, top_k)


def decode_reference(maps: np.ndarray, decode: DecodeConfig = REFERENCE_DECODE, conf: float | None = None,
                     top_k: int = 1, mask: np.ndarray | None = None) -> list[Grasp2D]:
    """Ranked grasps as the reference decodes them (module docstring, ``profile: reference``).

    Args:
        maps: ``(4, H, W)`` raw maps.
        decode: the profile's settings.
        conf: an extra minimum quality (exclusive) on top of ``peak_threshold``; None = none.
        top_k: maximum number of grasps.
        mask: optional ``(H, W)`` bool where grasp centres may lie.

    Returns:
        Grasp2D list, best first: centre ``(col, row)`` of the peak, angle = minus the smoothed
        reference angle (wrapped), opening = smoothed width, jaw = half of it, score = quality.
    """
    q, angle, width = reference_smooth(maps, decode)
    threshold = decode.peak_threshold if conf is None else max(decode.peak_threshold, conf)
    grasps = []
    for r, c in reference_peaks(q, decode.min_distance_px, threshold, top_k, mask).tolist():
        length = abs(float(width[r, c]))  # a negative opening is the same rectangle
        grasps.append(Grasp2D(float(c), float(r), wrap_angle(-float(angle[r, c])), length,
                              JAW_SIZE_FRACTION * length, float(q[r, c])))
    return grasps
