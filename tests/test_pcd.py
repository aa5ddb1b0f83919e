"""toolkit.pcd: the one PCD reader (ascii, binary, binary_compressed)."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from toolkit import pcd
from toolkit.errors import InputFileError


def _header(fields, n, data, types=None, sizes=None, height=1):
    types = types or ["F"] * len(fields)
    sizes = sizes or [4] * len(fields)
    return (f"VERSION 0.7\nFIELDS {' '.join(fields)}\nSIZE {' '.join(map(str, sizes))}\n"
            f"TYPE {' '.join(types)}\nCOUNT {' '.join('1' for _ in fields)}\nWIDTH {n // height}\n"
            f"HEIGHT {height}\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {data}\n").encode()


def _lzf_literals(raw: bytes) -> bytes:
    """A valid LZF block of literal runs only (32 bytes each)."""
    out = bytearray()
    for i in range(0, len(raw), 32):
        chunk = raw[i:i + 32]
        out += bytes([len(chunk) - 1]) + chunk
    return bytes(out)


def test_lzf_back_references_and_literals():
    # "abc" literal, then a back-reference of length 7 at distance 3 (overlapping): abcabcabca
    block = bytes([2]) + b"abc" + bytes([(5 << 5) | 0, 2])
    assert pcd.lzf_decompress(block, 10) == b"abcabcabca"
    with pytest.raises(InputFileError, match="corrupt"):
        pcd.lzf_decompress(bytes([(1 << 5), 9]), 3)  # a reference before the start
    with pytest.raises(InputFileError, match="corrupt"):
        pcd.lzf_decompress(block, 11)


def test_three_encodings_read_the_same(tmp_path):
    rng = np.random.default_rng(0)
    xyz = rng.normal(size=(6, 3)).astype(np.float32)
    xyz[2] = np.nan
    rgb = np.array([0x102030, 0xFF0000, 0, 0x00FF00, 0x0000FF, 0xABCDEF], np.uint32)
    fields = ["x", "y", "z", "rgb"]
    types = ["F", "F", "F", "U"]
    rows = "".join(f"{a!r} {b!r} {c!r} {int(v)}\n" for (a, b, c), v
                   in zip(xyz.tolist(), rgb))
    (tmp_path / "a.pcd").write_bytes(_header(fields, 6, "ascii", types) + rows.encode())
    rec = np.zeros(6, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("rgb", "<u4")])
    rec["x"], rec["y"], rec["z"], rec["rgb"] = xyz[:, 0], xyz[:, 1], xyz[:, 2], rgb
    (tmp_path / "b.pcd").write_bytes(_header(fields, 6, "binary", types, height=2) + rec.tobytes())
    colmajor = b"".join(rec[f].tobytes() for f in fields)
    block = _lzf_literals(colmajor)
    (tmp_path / "c.pcd").write_bytes(_header(fields, 6, "binary_compressed", types)
                                     + struct.pack("<II", len(block), len(colmajor)) + block)
    for name in ("a.pcd", "b.pcd", "c.pcd"):
        header, cols = pcd.read_pcd(tmp_path / name)
        got = np.column_stack([cols["x"], cols["y"], cols["z"]])
        np.testing.assert_array_equal(np.isnan(got), np.isnan(xyz))
        np.testing.assert_allclose(got[~np.isnan(got)], xyz[~np.isnan(xyz)])
        np.testing.assert_array_equal(pcd.decode_rgb(cols["rgb"], "U"),
                                      np.stack([(rgb >> 16) & 255, (rgb >> 8) & 255, rgb & 255], 1))
    assert pcd.read_pcd(tmp_path / "b.pcd")[0].height == 2
    (tmp_path / "d.pcd").write_bytes(_header(fields, 6, "binary_compressed", types)
                                     + struct.pack("<II", len(block), len(colmajor)) + block[:-5])
    with pytest.raises(InputFileError, match="d.pcd.*truncated"):
        pcd.read_pcd(tmp_path / "d.pcd")
