"""Writing Cornell-style PCD v0.7 ASCII clouds (fields ``x y z rgb index``), fast and byte-exact.

:func:`format_pcd_ascii_bytes` gives exactly the bytes of Python's ``"%.3f %.3f %.3f %.9g %d\n"``
formatting of each point (``rgb`` as the PCL packed float, ``index`` = row * 640 + col; tested
against that formula) but builds the text with vectorised numpy: ~30 ms instead of ~0.5 s for
250k points. :func:`toolkit.cornell.reader.format_pcd_ascii` is the str form.
"""

from __future__ import annotations

import numpy as np

PCD_HEADER = (
    "# .PCD v0.7 - Point Cloud Data file format\n"
    "VERSION 0.7\n"
    "FIELDS x y z rgb index\n"
    "SIZE 4 4 4 4 4\n"
    "TYPE F F F F U\n"
    "COUNT 1 1 1 1 1\n"
    "WIDTH {n}\n"
    "HEIGHT 1\n"
    "VIEWPOINT 0 0 0 1 0 0 0\n"
    "POINTS {n}\n"
    "DATA ascii\n"
)

def fixed_point_rows(values, decimals: int, out: np.ndarray | None = None) -> np.ndarray:
    """``(N,)`` numbers -> ``(W, N)`` uint8 ASCII of ``"%.{decimals}f" % v`` (column-major: row
    ``k`` holds character ``k`` of every number), right-aligned, NUL-padded on the left.

    Exact for float32 inputs (a float32 is never within rounding error of a decimal tie at
    ``decimals <= 4``) and for integers with ``decimals = 0``. Negative values, including ones
    that round to zero, get a ``-`` like Python's formatting.

    Args:
        values: ``(N,)`` float32 or integer array.
        decimals: digits after the point.
        out: optional zeroed ``(fixed_point_width(values, decimals), N)`` uint8 array to fill.
    """
    v = np.asarray(values)
    neg = np.signbit(v) if v.dtype.kind == "f" else v < 0
    scaled = _scaled(v, decimals)
    n = len(scaled)
    maxd = _max_digits(scaled, decimals)
    width = 1 + maxd + (1 if decimals > 0 else 0)
    if out is None:
        out = np.zeros((width, n), np.uint8)
    rest = scaled.astype(np.int32 if maxd <= 9 else np.int64)
    digit = np.empty(n, rest.dtype)
    for k in range(maxd):  # k-th digit from the right
        row = out[width - 1 - k - (1 if (decimals > 0 and k >= decimals) else 0)]
        if k > decimals:
            lead = rest == 0  # a leading zero is padding
        np.divmod(rest, 10, out=(rest, digit))
        np.add(digit, ord("0"), out=row, casting="unsafe")
        if k > decimals:
            row[lead] = 0
    if decimals > 0:
        out[width - 1 - decimals] = ord(".")
    n_digits = np.full(n, decimals + 1, np.int64)
    for k in range(decimals + 1, maxd):
        n_digits += scaled >= 10 ** k
    cols = np.flatnonzero(neg)
    out[(width - 1 - n_digits - (1 if decimals > 0 else 0))[cols], cols] = ord("-")
    return out


def _scaled(v: np.ndarray, decimals: int) -> np.ndarray:
    if v.dtype.kind in "iu" and decimals == 0:
        return np.abs(v.astype(np.int64))
    return np.abs(np.round(v.astype(np.float64) * 10.0 ** decimals)).astype(np.int64)


def _max_digits(scaled: np.ndarray, decimals: int) -> int:
    big = int(scaled.max()) if len(scaled) else 0
    return max(len(str(big)), decimals + 1)


def g9_rows(values_f32: np.ndarray) -> np.ndarray:
    """``(N,)`` float32 -> ``(W, N)`` uint8 ASCII of ``"%.9g"``, left-aligned, NUL-padded (each
    distinct value is formatted once)."""
    v = np.asarray(values_f32, np.float32)
    uniq, inv = np.unique(v.view(np.uint32), return_inverse=True)
    strs = np.array([f"{float(x):.9g}" for x in uniq.view(np.float32)], dtype="S")
    if not len(uniq):
        return np.zeros((1, 0), np.uint8)
    table = np.frombuffer(strs.tobytes(), np.uint8).reshape(len(uniq), strs.dtype.itemsize)
    return np.ascontiguousarray(table.T)[:, inv.reshape(-1)]


def pack_rgb_float(rgb: np.ndarray) -> np.ndarray:
    """``(N, 3)`` uint8 -> ``(N,)`` float32 whose bits are ``0x00RRGGBB`` (PCL packing)."""
    c = np.asarray(rgb, np.uint8).reshape(-1, 3).astype(np.uint32)
    return ((c[:, 0] << 16) | (c[:, 1] << 8) | c[:, 2]).view(np.float32)


def format_pcd_ascii_bytes(points_mm, rgb, index, decimals: int = 3) -> bytes:
    """PCD v0.7 ASCII ``x y z rgb index`` as bytes.

    The lines are assembled column-major as a ``(W, N)`` character table with NUL padding,
    transposed once, and the padding deleted with ``bytes.translate``.

    Args:
        points_mm: ``(N, 3)`` coordinates in mm (cast to float32 first, like the reader's writer).
        rgb: ``(N, 3)`` uint8 colours.
        index: ``(N,)`` pixel indexes ``row * 640 + col``.
        decimals: digits after the point for coordinates.
    """
    p = np.asarray(points_mm, dtype=np.float32).reshape(-1, 3)
    n = len(p)
    header = PCD_HEADER.format(n=n).encode("ascii")
    if n == 0:
        return header
    fields = [fixed_point_rows(p[:, k], decimals) for k in range(3)]
    fields.append(g9_rows(pack_rgb_float(rgb)))
    fields.append(fixed_point_rows(np.asarray(index, np.int64), 0))
    table = np.empty((sum(len(f) for f in fields) + len(fields), n), np.uint8)
    r = 0
    for k, f in enumerate(fields):
        table[r:r + len(f)] = f
        table[r + len(f)] = ord("\n") if k == len(fields) - 1 else ord(" ")
        r += len(f) + 1
    return header + table.T.tobytes().translate(None, b"\x00")
