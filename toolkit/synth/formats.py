"""Cornell ``cpos``/``cneg`` rectangle text as the synthetic generator writes it (clouds are written
with :func:`toolkit.cornell.pcd_text.format_pcd_ascii_bytes`, the reader's own format)."""

from __future__ import annotations

import numpy as np


def format_rects(corners, decimals: int = 2, crlf: bool = True) -> str:
    """Cornell ``cpos``/``cneg`` text: 4 lines ``x y`` per rectangle, first edge = closing direction.

    Args:
        corners: ``(N, 4, 2)`` pixel corners in the toolkit's order.
        decimals: digits after the point.
        crlf: ``\\r\\n`` line ends (as Cornell ships) instead of ``\\n``.
    """
    end = "\r\n" if crlf else "\n"
    c = np.asarray(corners, float).reshape(-1, 2)
    return "".join(f"{x:.{decimals}f} {y:.{decimals}f}{end}" for x, y in c)
