"""Contact sheets (tiles of images) and crops around the content of an image."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


def crop_around(img: np.ndarray, xyxy, aspect_wh: float | None = 4 / 3, grow: float = 1.4,
                min_side_frac: float = 0.25, min_side_px: int = 0) -> np.ndarray:
    """The part of ``img`` around a box, grown, with a fixed aspect ratio, kept inside the image.

    Args:
        img: ``(H, W, ...)`` image.
        xyxy: ``(x0, y0, x1, y1)`` region of interest in pixels.
        aspect_wh: width / height of the crop (None: the grown box's own).
        grow: factor on the box's size.
        min_side_frac: the crop's width is at least this share of the image's.
        min_side_px: and at least this many pixels.

    Returns:
        A view of ``img``.
    """
    h, w = img.shape[:2]
    x0, y0, x1, y1 = (float(v) for v in xyxy)
    cw = max((x1 - x0) * grow, w * min_side_frac, min_side_px)
    ch = max((y1 - y0) * grow, min_side_px)
    if aspect_wh:
        cw = max(cw, ch * aspect_wh)
        cw = min(cw, w, h * aspect_wh)
        ch = cw / aspect_wh
    cw, ch = min(cw, w), min(ch, h)
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    left = int(round(min(max(cx - cw / 2, 0), w - cw)))
    top = int(round(min(max(cy - ch / 2, 0), h - ch)))
    return img[top:top + max(int(round(ch)), 1), left:left + max(int(round(cw)), 1)]


def points_box(points_xy) -> tuple[float, float, float, float] | None:
    """``(x0, y0, x1, y1)`` around ``(..., 2)`` points, or None when there are none."""
    pts = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if not len(pts):
        return None
    (x0, y0), (x1, y1) = pts.min(axis=0), pts.max(axis=0)
    return float(x0), float(y0), float(x1), float(y1)


def tile(images: Sequence[np.ndarray], cols: int, tile_wh: tuple[int, int] | None = None,
         background: int = 40) -> np.ndarray | None:
    """One image of ``images`` in a grid, ``cols`` per row, each resized to ``tile_wh``.

    Args:
        images: ``(H, W, 3)`` uint8 images.
        cols: tiles per row (fewer when there are fewer images).
        tile_wh: ``(width, height)`` of each tile (default: the first image's size).
        background: grey level of empty cells.

    Returns:
        ``(rows * th, cols * tw, 3)`` uint8, or None for no images.
    """
    import cv2

    if not images:
        return None
    tw, th = tile_wh or (images[0].shape[1], images[0].shape[0])
    cols = max(1, min(cols, len(images)))
    rows = math.ceil(len(images) / cols)
    sheet = np.full((rows * th, cols * tw, 3), background, np.uint8)
    for k, im in enumerate(images):
        r, c = divmod(k, cols)
        if im.shape[1] != tw or im.shape[0] != th:
            im = cv2.resize(im, (tw, th), interpolation=cv2.INTER_AREA)
        sheet[r * th:(r + 1) * th, c * tw:(c + 1) * tw] = im
    return sheet


def encode_jpeg_b64(rgb: np.ndarray, max_side_px: int = 320, quality: int = 85) -> str:
    """An RGB image shrunk to ``max_side_px`` and encoded as base64 JPEG (for HTML)."""
    import base64

    import cv2

    h, w = rgb.shape[:2]
    s = max_side_px / max(h, w)
    small = cv2.resize(rgb, (max(int(w * s), 1), max(int(h * s), 1)), interpolation=cv2.INTER_AREA) if s < 1 else rgb
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(np.ascontiguousarray(small), cv2.COLOR_RGB2BGR),
                           [cv2.IMWRITE_JPEG_QUALITY, quality])
    return base64.b64encode(buf.tobytes()).decode("ascii") if ok else ""
