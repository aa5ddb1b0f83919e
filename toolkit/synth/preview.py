"""Contact sheet of generated scenes with their rectangles (``grasptk synth --preview``)."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from toolkit.io import atomic_write_image
from toolkit.viz.draw import caption, draw_points, draw_rectangles, draw_segments
from toolkit.viz.sheet import tile

GREEN, RED, YELLOW, CYAN = (60, 200, 60), (230, 50, 50), (255, 220, 0), (0, 200, 255)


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
            if rec["edges"]:
                draw_segments(img, [e["p0"] for e in rec["edges"]], [e["p1"] for e in rec["edges"]], CYAN)
            for c in rec["corners"]:
                draw_points(img, [c["x"], c["y"]], CYAN, 3.0, filled=not c["curved"])
        for kind, colour in (("negatives", RED), ("positives", GREEN)):
            draw_rectangles(img, [r["corners"] for r in rec[kind]], colour, 2, first_edge_colour=YELLOW,
                            first_edge_extra_px=0)
        caption(img, f"{rec['id']} {rec['category']}", (8, 22), 0.6)
        tiles.append(img)
    if not tiles:
        return np.zeros((10, 10, 3), np.uint8)
    h, w = tiles[0].shape[:2]
    return tile(tiles, cols, (int(round(w * scale)), int(round(h * scale))), background=255)


def write_preview(root, path=None, n: int = 12) -> Path:
    """Write :func:`contact_sheet` to ``path`` (default ``root/preview.png``)."""
    root = Path(root)
    path = Path(path) if path else root / "preview.png"
    atomic_write_image(path, cv2.cvtColor(contact_sheet(root, n), cv2.COLOR_RGB2BGR))
    return path
