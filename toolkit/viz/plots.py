"""Line charts drawn with OpenCV into PNG bytes (no matplotlib: a report renders in milliseconds).

One function, :func:`line_panels_png`, draws a row-major grid of panels; each panel is a
:class:`Panel` with any number of named series. Used by the evaluation reports (accuracy against
the thresholds) and by training runs (loss and metric curves).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

#: series colours (BGR, as OpenCV draws): blue, orange, green, red, purple, brown, pink, grey
PALETTE = ((180, 119, 31), (14, 127, 255), (44, 160, 44), (40, 39, 214), (189, 103, 148),
           (75, 86, 140), (194, 119, 227), (127, 127, 127))


@dataclass(frozen=True)
class Panel:
    """One chart.

    Attributes:
        series: label -> ``(xs, ys)`` sequences (NaN ys leave gaps).
        title, xlabel, ylabel: texts.
        ylim: ``(lo, hi)`` or None to fit the data.
        vline_x: x of a dashed reference line, or None.
    """

    series: Mapping[str, tuple[Sequence[float], Sequence[float]]]
    title: str = ""
    xlabel: str = ""
    ylabel: str = ""
    ylim: tuple[float, float] | None = None
    vline_x: float | None = None
    markers: bool = True
    legend: bool = True


def nice_ticks(lo: float, hi: float, n: int = 5) -> list[float]:
    """About ``n`` round tick values covering ``[lo, hi]`` (steps of 1, 2 or 5 x 10^k)."""
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        return [lo] if math.isfinite(lo) else [0.0]
    raw = (hi - lo) / max(n, 1)
    mag = 10 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1, 2, 5, 10) if m * mag >= raw)
    start = math.ceil(lo / step - 1e-9) * step
    return [round(start + k * step, 10) for k in range(int((hi - start) / step + 1e-9) + 1)]


def _fmt(v: float) -> str:
    return f"{v:.0f}" if abs(v - round(v)) < 1e-9 and abs(v) >= 1 else f"{v:.3g}"


def _finite_range(values: list[float], pad_frac: float = 0.05) -> tuple[float, float]:
    v = [x for x in values if math.isfinite(x)]
    if not v:
        return 0.0, 1.0
    lo, hi = min(v), max(v)
    if hi - lo < 1e-12:
        lo, hi = lo - 0.5, hi + 0.5
    pad = (hi - lo) * pad_frac
    return lo - pad, hi + pad


def _draw_panel(canvas: np.ndarray, panel: Panel, x0: int, y0: int, w: int, h: int) -> None:
    import cv2

    font, grey, black = cv2.FONT_HERSHEY_SIMPLEX, (200, 200, 200), (30, 30, 30)
    left, right, top, bottom = 52, 12, 24, 40
    ax0, ay0, ax1, ay1 = x0 + left, y0 + top, x0 + w - right, y0 + h - bottom
    xs_all = [float(x) for xs, _ in panel.series.values() for x in xs]
    ys_all = [float(y) for _, ys in panel.series.values() for y in ys]
    xlo, xhi = _finite_range(xs_all, 0.03)
    ylo, yhi = panel.ylim or _finite_range(ys_all)

    def px(x, y):
        u = ax0 + (x - xlo) / (xhi - xlo) * (ax1 - ax0)
        v = ay1 - (y - ylo) / (yhi - ylo) * (ay1 - ay0)
        return int(round(u)), int(round(v))

    for t in nice_ticks(ylo, yhi):
        if ylo <= t <= yhi:
            _, v = px(xlo, t)
            cv2.line(canvas, (ax0, v), (ax1, v), (235, 235, 235), 1)
            cv2.putText(canvas, _fmt(t), (x0 + 4, v + 4), font, 0.35, black, 1, cv2.LINE_AA)
    for t in nice_ticks(xlo, xhi, 6):
        if xlo <= t <= xhi:
            u, _ = px(t, ylo)
            cv2.line(canvas, (u, ay1), (u, ay1 + 3), black, 1)
            cv2.putText(canvas, _fmt(t), (u - 8, ay1 + 15), font, 0.35, black, 1, cv2.LINE_AA)
    cv2.rectangle(canvas, (ax0, ay0), (ax1, ay1), grey, 1)
    if panel.vline_x is not None and xlo <= panel.vline_x <= xhi:
        u, _ = px(panel.vline_x, ylo)
        for v in range(ay0, ay1, 8):
            cv2.line(canvas, (u, v), (u, min(v + 4, ay1)), (150, 150, 150), 1)
    for k, (label, (xs, ys)) in enumerate(panel.series.items()):
        colour = PALETTE[k % len(PALETTE)]
        pts = [px(float(x), float(y)) for x, y in zip(xs, ys) if math.isfinite(float(x)) and math.isfinite(float(y))]
        if len(pts) > 1:
            cv2.polylines(canvas, [np.array(pts, np.int32).reshape(-1, 1, 2)], False, colour, 2, cv2.LINE_AA)
        if panel.markers:
            for p in pts:
                cv2.circle(canvas, p, 3, colour, -1, cv2.LINE_AA)
        if panel.legend and label:
            ly = ay0 + 14 + 14 * k
            cv2.line(canvas, (ax1 - 120, ly - 4), (ax1 - 104, ly - 4), colour, 2, cv2.LINE_AA)
            cv2.putText(canvas, str(label)[:18], (ax1 - 100, ly), font, 0.35, black, 1, cv2.LINE_AA)
    cv2.putText(canvas, panel.title[:60], (ax0, y0 + 16), font, 0.45, black, 1, cv2.LINE_AA)
    cv2.putText(canvas, panel.xlabel[:70], (ax0, y0 + h - 10), font, 0.38, black, 1, cv2.LINE_AA)
    if panel.ylabel:
        label = np.full((16, ay1 - ay0, 3), 255, np.uint8)
        cv2.putText(label, panel.ylabel[:40], (2, 12), font, 0.38, black, 1, cv2.LINE_AA)
        canvas[ay0:ay1, x0 + 2:x0 + 18] = np.rot90(label)[: ay1 - ay0, :16]


def line_panels(panels: Sequence[Panel], cols: int = 2, panel_wh: tuple[int, int] = (420, 280)) -> np.ndarray:
    """``(H, W, 3)`` uint8 BGR image of ``panels`` in a grid of ``cols`` columns."""
    cols = max(1, min(cols, len(panels) or 1))
    rows = max(1, math.ceil(len(panels) / cols))
    w, h = panel_wh
    canvas = np.full((rows * h, cols * w, 3), 255, np.uint8)
    for k, panel in enumerate(panels):
        r, c = divmod(k, cols)
        _draw_panel(canvas, panel, c * w, r * h, w, h)
    return canvas


def line_panels_png(panels: Sequence[Panel], cols: int = 2, panel_wh: tuple[int, int] = (420, 280)) -> bytes:
    """:func:`line_panels` encoded as PNG bytes."""
    import cv2

    ok, buf = cv2.imencode(".png", line_panels(panels, cols, panel_wh))
    if not ok:  # pragma: no cover - encoding a uint8 image cannot fail
        raise RuntimeError("PNG encoding failed")
    return buf.tobytes()
