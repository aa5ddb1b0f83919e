"""Training target maps from ground-truth rectangles."""

from __future__ import annotations

import math

import numpy as np

from toolkit.geometry import corners_to_rect
from toolkit.models.grasp_network.network import MAP_NAMES

# --------------------------------------------------------------------------------------------
# targets


def make_targets(corners_in: np.ndarray, imgsz: int, max_width_px: float) -> np.ndarray:
    """Training maps from positive rectangles in input pixels.

    Args:
        corners_in: ``(N, 4, 2)`` Cornell-order corners in input pixels.
        imgsz: map side ``S``.
        max_width_px: width normalisation.

    Returns:
        ``(4, S, S)`` float32 in :data:`MAP_NAMES` order (see the module docstring).
    """
    maps = np.zeros((len(MAP_NAMES), imgsz, imgsz), dtype=np.float32)
    c = np.asarray(corners_in, dtype=np.float64).reshape(-1, 4, 2)
    if not len(c):
        return maps
    centres = np.arange(imgsz) + 0.5
    for x, y, a, w, h in corners_to_rect(c):
        # bounding box of the filled part, then an exact centre-in-rectangle test
        ca, sa = abs(math.cos(a)), abs(math.sin(a))
        ext_x, ext_y = ca * w / 6 + sa * h / 2, sa * w / 6 + ca * h / 2
        c0, c1 = max(int(math.floor(x - ext_x)), 0), min(int(math.ceil(x + ext_x)) + 1, imgsz)
        r0, r1 = max(int(math.floor(y - ext_y)), 0), min(int(math.ceil(y + ext_y)) + 1, imgsz)
        if c0 >= c1 or r0 >= r1:
            continue
        dx = centres[None, c0:c1] - x
        dy = centres[r0:r1, None] - y
        u = dx * math.cos(a) + dy * math.sin(a)
        v = -dx * math.sin(a) + dy * math.cos(a)
        inside = (np.abs(u) <= w / 6 + 1e-9) & (np.abs(v) <= h / 2 + 1e-9)
        for k, value in enumerate((1.0, math.cos(2 * a), math.sin(2 * a), min(w / max_width_px, 1.0))):
            maps[k, r0:r1, c0:c1][inside] = value
    return maps


