"""Contact sheet of generated scenes with their rectangles (``grasptk synth --preview``)."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from toolkit.io import atomic_write_image

GREEN, RED, YELLOW, CYAN = (60, 200, 60), (230, 50, 50), (255, 220, 0), (0, 200, 255)


def draw_rects(img_rgb: np.ndarray, corners, colour, first_edge=YELLOW, thickness: int = 2) -> None:
    """Draw ``(N, 4, 2)`` rectangles in place; the first edge (closing direction) in ``first_edge``, thicker."""
    for c in np.asarray(corners, float).reshape(-1, 4, 2):
        pts = np.round(c * 16).astype(np.int32)
        cv2.polylines(img_rgb, [pts], True, colour, thickness, cv2.LINE_AA, shift=4)
        cv2.line(img_rgb, tuple(pts[0]), tuple(pts[1]), first_edge, thickness, cv2.LINE_AA, shift=4)


def contact_sheet(root, n: int = 12, cols: int = 4, scale: float = 0.5, draw_truth: bool = True) -> np.ndarray:
    """``(H, W, 3)`` uint8 RGB grid of the first ``n`` scenes of a generated set.

    Positives green, negatives red, each rectangle's first edge yellow; with ``draw_truth`` the
    ``synth.json`` edges (cyan) and corners (cyan dots, hollow when curved) too.
    """
    root = Path(root)
    meta = json.loads((root / "synth.json").read_text(encoding="utf-8"))
    scenes = list(meta["scenes"].values())[:n]
    tiles = []
    for rec in scenes:
        stem = root / rec["folder"] / rec["id"]
        img = cv2.cvtColor(cv2.imread(f"{stem}r.png", cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
        if draw_truth:
            for e in rec["edges"]:
                p0 = tuple(int(round(v)) for v in e["p0"])
                p1 = tuple(int(round(v)) for v in e["p1"])
                cv2.line(img, p0, p1, CYAN, 1, cv2.LINE_AA)
            for c in rec["corners"]:
                cv2.circle(img, (int(round(c["x"])), int(round(c["y"]))), 3, CYAN, 1 if c["curved"] else -1, cv2.LINE_AA)
        draw_rects(img, [r["corners"] for r in rec["negatives"]], RED)
        draw_rects(img, [r["corners"] for r in rec["positives"]], GREEN)
        cv2.putText(img, f"{rec['id']} {rec['category']}", (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (20, 20, 20), 2, cv2.LINE_AA)
        tiles.append(cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA))
    if not tiles:
        return np.zeros((10, 10, 3), np.uint8)
    h, w = tiles[0].shape[:2]
    rows = -(-len(tiles) // cols)
    sheet = np.full((rows * h, min(cols, len(tiles)) * w, 3), 255, np.uint8)
    for k, t in enumerate(tiles):
        r, c = divmod(k, cols)
        sheet[r * h:(r + 1) * h, c * w:(c + 1) * w] = t
    return sheet


def write_preview(root, path=None, n: int = 12) -> Path:
    """Write :func:`contact_sheet` to ``path`` (default ``root/preview.png``)."""
    root = Path(root)
    path = Path(path) if path else root / "preview.png"
    atomic_write_image(path, cv2.cvtColor(contact_sheet(root, n), cv2.COLOR_RGB2BGR))
    return path
