"""Rectangles, points, outlines and captions drawn on images (see :mod:`toolkit.viz`)."""

from __future__ import annotations

import numpy as np

#: sub-pixel precision of every drawn coordinate: 4 bits (1/16 px)
SHIFT = 4
_SCALE = 1 << SHIFT


def to_fixed(points_xy) -> np.ndarray:
    """``(..., 2)`` float pixels -> int32 fixed-point coordinates for OpenCV's ``shift``."""
    return np.round(np.asarray(points_xy, dtype=np.float64) * _SCALE).astype(np.int32)


def draw_rectangles(img: np.ndarray, corners, colour, thickness: int = 1, first_edge_colour=None,
                    first_edge_extra_px: int = 1) -> np.ndarray:
    """Draw ``(N, 4, 2)`` rectangles on ``img`` in place; the first edge (p0 -> p1) thicker.

    Args:
        img: ``(H, W, 3)`` uint8, drawn on in place (and returned).
        corners: ``(N, 4, 2)`` or ``(4, 2)`` float pixel corners.
        colour: outline colour, in ``img``'s channel order.
        thickness: outline thickness in pixels.
        first_edge_colour: colour of the first edge (default: ``colour``).
        first_edge_extra_px: extra thickness of the first edge.
    """
    import cv2

    for c in np.asarray(corners, dtype=np.float64).reshape(-1, 4, 2):
        if not np.all(np.isfinite(c)):
            continue
        pts = to_fixed(c)
        cv2.polylines(img, [pts.reshape(-1, 1, 2)], True, colour, thickness, cv2.LINE_AA, shift=SHIFT)
        cv2.line(img, tuple(int(v) for v in pts[0]), tuple(int(v) for v in pts[1]),
                 first_edge_colour or colour, thickness + first_edge_extra_px, cv2.LINE_AA, shift=SHIFT)
    return img


def draw_points(img: np.ndarray, points_xy, colour, radius_px: float = 3.0, filled: bool = True) -> np.ndarray:
    """Dots at ``(N, 2)`` float pixel positions (in place); non-finite points are skipped."""
    import cv2

    for p in np.asarray(points_xy, dtype=np.float64).reshape(-1, 2):
        if np.all(np.isfinite(p)):
            cv2.circle(img, tuple(int(v) for v in to_fixed(p)), int(round(radius_px * _SCALE)), colour,
                       -1 if filled else 1, cv2.LINE_AA, shift=SHIFT)
    return img


def draw_segments(img: np.ndarray, p0_xy, p1_xy, colour, thickness: int = 1) -> np.ndarray:
    """Line segments from ``(N, 2)`` ``p0`` to ``(N, 2)`` ``p1`` (in place)."""
    import cv2

    for a, b in zip(to_fixed(np.reshape(p0_xy, (-1, 2))), to_fixed(np.reshape(p1_xy, (-1, 2)))):
        cv2.line(img, tuple(int(v) for v in a), tuple(int(v) for v in b), colour, thickness, cv2.LINE_AA, shift=SHIFT)
    return img


def outline_mask(img: np.ndarray, mask: np.ndarray, colour=(255, 255, 255)) -> np.ndarray:
    """The outline of a ``(H, W)`` bool mask drawn on ``img`` (in place)."""
    import cv2

    if mask is not None and mask.any():
        contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        cv2.drawContours(img, contours, -1, colour, 1, cv2.LINE_AA)
    return img


def caption(img: np.ndarray, text: str, origin_xy=(6, 18), scale: float = 0.5) -> np.ndarray:
    """Legible text on any background: white on a black halo (in place)."""
    import cv2

    if text:
        cv2.putText(img, text, origin_xy, cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(img, text, origin_xy, cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), 1, cv2.LINE_AA)
    return img
