"""A generative residual grasp network (GR-ConvNet family) and the decoding of its maps.

The network maps an ``(B, C, S, S)`` input (RGB, depth or depth+RGB) to four per-pixel maps of
the same size, stacked as one ``(B, 4, S, S)`` tensor in this channel order (:data:`MAP_NAMES`):

0. ``quality``: grasp quality, trained towards 1 inside the central third of every ground-truth
   rectangle and 0 elsewhere (no output activation, as the reference);
1. ``cos2t`` and 2. ``sin2t``: ``cos(2 theta)`` and ``sin(2 theta)`` of the closing direction
   ``theta`` (:mod:`toolkit.geometry` convention: ``atan2(dy, dx)`` in pixel coordinates, wrapped
   to ``[-pi/2, pi/2)``; the doubled angle makes a grasp and its half turn the same value);
3. ``width``: the opening along the closing direction in input pixels divided by
   ``max_width_px`` (150 by default).

Architecture (after Kumra et al., GR-ConvNet): a 3-layer convolutional encoder (9x9 stride 1,
4x4 stride 2, 4x4 stride 2; channels ``c, 2c, 4c``; batch norm + ReLU), ``residual_blocks``
residual blocks at ``4c`` channels, a decoder of two 4x4 stride-2 transposed convolutions
(``2c``, ``c``) and a 9x9 convolution, then four 1x1 heads. ``S`` must be a multiple of 4; the
output has exactly the input's size.

Decoding (:func:`decode_maps`, numpy + scipy only, shared by the PyTorch and ONNX predictors):
quality, cos and sin maps are Gaussian-smoothed (``sigma`` 2 px; the width map 1 px, as the
reference), peaks are local maxima of the smoothed quality within ``min_distance_px`` (a
max-filter NMS followed by a greedy distance suppression that also resolves plateaus), the angle
is ``0.5 * atan2(sin, cos)`` at the peak, the opening width is ``width * max_width_px``, and the
jaw size is **half the opening width** (the reference implementation's rule). Peak pixel
``(col, row)`` becomes the grasp centre ``(col + 0.5, row + 0.5)`` (pixel centres, toolkit
convention).

``torch`` is imported only by :func:`build_model` and friends, so importing this module for
decoding stays light.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from toolkit.geometry import Grasp2D, wrap_angle

__all__ = [
    "MAP_NAMES",
    "INPUT_CHANNELS",
    "NetConfig",
    "DecodeConfig",
    "build_model",
    "decode_maps",
    "smooth_maps",
    "find_peaks",
]

MAP_NAMES = ("quality", "cos2t", "sin2t", "width")

#: Input kinds and their channel layouts (depth first, as the reference RGB-D network).
INPUT_CHANNELS = {"rgb": ("r", "g", "b"), "depth": ("depth",), "rgbd": ("depth", "r", "g", "b")}

#: Jaw size of a decoded grasp as a fraction of its opening width (reference rule).
JAW_SIZE_FRACTION = 0.5


@dataclass(frozen=True)
class NetConfig:
    """Network size.

    Attributes:
        input: ``rgb``, ``depth`` or ``rgbd`` (see :data:`INPUT_CHANNELS`).
        channels: base channel count ``c`` (encoder ``c, 2c, 4c``).
        residual_blocks: number of residual blocks at ``4c`` channels.
        dropout: dropout before the heads (0 disables it).
    """

    input: str = "rgbd"
    channels: int = 16
    residual_blocks: int = 3
    dropout: float = 0.0

    def __post_init__(self) -> None:
        if self.input not in INPUT_CHANNELS:
            raise ValueError(f"input must be one of {', '.join(INPUT_CHANNELS)}, got {self.input!r}")
        if self.channels < 1 or self.residual_blocks < 0:
            raise ValueError("channels must be >= 1 and residual_blocks >= 0")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {self.dropout}")

    @property
    def in_channels(self) -> int:
        return len(INPUT_CHANNELS[self.input])


@dataclass(frozen=True)
class DecodeConfig:
    """Map decoding settings (see the module docstring).

    Attributes:
        max_width_px: opening width (input px) that the width map's 1.0 stands for.
        quality_sigma_px: Gaussian sigma on the quality, cos and sin maps (0 = none).
        width_sigma_px: Gaussian sigma on the width map (0 = none).
        min_distance_px: minimum distance between two peaks (input px).
    """

    max_width_px: float = 150.0
    quality_sigma_px: float = 2.0
    width_sigma_px: float = 1.0
    min_distance_px: int = 10


# --------------------------------------------------------------------------------------------
# model (torch)


@functools.cache
def _module_classes():
    """The torch module classes, defined on first use so that importing this file needs no torch."""
    import torch
    from torch import nn

    class ResidualBlock(nn.Module):
        """Two 3x3 conv + batch norm layers with an identity shortcut."""

        def __init__(self, channels: int) -> None:
            super().__init__()
            self.conv1 = nn.Conv2d(channels, channels, 3, padding=1)
            self.bn1 = nn.BatchNorm2d(channels)
            self.conv2 = nn.Conv2d(channels, channels, 3, padding=1)
            self.bn2 = nn.BatchNorm2d(channels)

        def forward(self, x):
            y = torch.relu(self.bn1(self.conv1(x)))
            return x + self.bn2(self.conv2(y))

    def conv_bn(cin: int, cout: int, k: int, s: int, p: int) -> nn.Sequential:
        return nn.Sequential(nn.Conv2d(cin, cout, k, stride=s, padding=p), nn.BatchNorm2d(cout), nn.ReLU())

    def deconv_bn(cin: int, cout: int) -> nn.Sequential:
        return nn.Sequential(nn.ConvTranspose2d(cin, cout, 4, stride=2, padding=1), nn.BatchNorm2d(cout),
                             nn.ReLU())

    class GRConvNet(nn.Module):
        """``(B, C, S, S)`` -> ``(B, 4, S, S)`` maps (quality, cos2t, sin2t, width); ``S % 4 == 0``."""

        def __init__(self, cfg: NetConfig) -> None:
            super().__init__()
            c = cfg.channels
            self.cfg = cfg
            self.encoder = nn.Sequential(conv_bn(cfg.in_channels, c, 9, 1, 4), conv_bn(c, 2 * c, 4, 2, 1),
                                         conv_bn(2 * c, 4 * c, 4, 2, 1))
            self.residual = nn.Sequential(*[ResidualBlock(4 * c) for _ in range(cfg.residual_blocks)])
            self.decoder = nn.Sequential(deconv_bn(4 * c, 2 * c), deconv_bn(2 * c, c),
                                         nn.Conv2d(c, c, 9, padding=4), nn.ReLU())
            self.dropout = nn.Dropout(cfg.dropout) if cfg.dropout > 0 else nn.Identity()
            self.heads = nn.ModuleList([nn.Conv2d(c, 1, 1) for _ in MAP_NAMES])

        def forward(self, x):
            y = self.dropout(self.decoder(self.residual(self.encoder(x))))
            return torch.cat([head(y) for head in self.heads], dim=1)

    return GRConvNet, ResidualBlock


def build_model(cfg: NetConfig):
    """A freshly initialised network (a ``torch.nn.Module``) for ``cfg``."""
    net_cls, _ = _module_classes()
    return net_cls(cfg)


# --------------------------------------------------------------------------------------------
# decoding (numpy)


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
    rows, cols = np.nonzero(is_max)
    order = np.argsort(-q[rows, cols], kind="stable")
    taken: list[tuple[int, int]] = []
    for r, c in zip(rows[order].tolist(), cols[order].tolist()):
        if len(taken) >= top_k:
            break
        if all(max(abs(r - tr), abs(c - tc)) > d for tr, tc in taken):
            taken.append((r, c))
    return np.asarray(taken, dtype=np.int64).reshape(-1, 2)


def decode_maps(maps: np.ndarray, decode: DecodeConfig | None = None, conf: float | None = None,
                top_k: int = 5, smoothed: bool = False, mask: np.ndarray | None = None) -> list[Grasp2D]:
    """Ranked grasps in input pixels from one image's raw maps.

    Args:
        maps: ``(4, H, W)`` in :data:`MAP_NAMES` order (width normalised by ``max_width_px``).
        decode: decoding settings (defaults if None).
        conf: minimum smoothed quality (exclusive); None keeps every peak.
        top_k: maximum number of grasps.
        smoothed: the maps are already smoothed (skip :func:`smooth_maps`).
        mask: optional ``(H, W)`` bool where grasp centres may lie (see :func:`find_peaks`).

    Returns:
        Grasp2D list, best first; ``score`` = smoothed quality at the peak, jaw size (``height``)
        = half the opening width.
    """
    decode = decode or DecodeConfig()
    m = np.asarray(maps, dtype=np.float64) if smoothed else smooth_maps(maps, decode)
    peaks = find_peaks(m[0], decode.min_distance_px, conf, top_k, mask)
    grasps = []
    for r, c in peaks.tolist():
        angle = wrap_angle(0.5 * math.atan2(m[2, r, c], m[1, r, c]))
        width_px = max(float(m[3, r, c]), 0.0) * decode.max_width_px
        grasps.append(Grasp2D(c + 0.5, r + 0.5, angle, width_px, JAW_SIZE_FRACTION * width_px, float(m[0, r, c])))
    return grasps
