"""The one PCD reader: header, and ``ascii`` / ``binary`` / ``binary_compressed`` bodies (numpy only).

Used by :func:`toolkit.pointcloud.read_cloud` (any PCD, metres) and by the Cornell reader
(:func:`toolkit.cornell.reader.parse_pcd_ascii`: ``x y z rgb index`` clouds in mm), each adding
its own field requirements.

    header = parse_pcd_header(lines, source)            # FIELDS, SIZE, TYPE, COUNT, POINTS, DATA
    header, columns = read_pcd(path)                     # {"x": (N,), "rgb": (N,), ...}

* Header: keywords checked (an unknown keyword, a bad number or mismatched FIELDS/SIZE/TYPE/COUNT
  lengths is an :class:`~toolkit.errors.InputFileError` with its line).
* ``ascii``: one vectorised ``np.fromstring`` over the body; a bad row is found and named with
  its line only when that fails.
* ``binary``: one structured ``np.frombuffer`` (row-major records).
* ``binary_compressed``: PCL's layout, ``uint32 compressed size, uint32 size`` then an LZF block
  holding the fields one after the other (column-major); decompressed by :func:`lzf_decompress`.

Field values come back as ``(N,)`` arrays (``(N, COUNT)`` when ``COUNT > 1``), float64 for
``ascii``, the stored type for binary bodies (``rgb`` packed floats keep their bits).
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from toolkit.errors import InputFileError

__all__ = ["PcdHeader", "DATA_KINDS", "parse_pcd_header", "split_header", "parse_pcd_body",
           "read_pcd", "read_pcd_header", "lzf_decompress", "decode_rgb"]

DATA_KINDS = ("ascii", "binary", "binary_compressed")
_KEYS = ("VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT", "VIEWPOINT", "POINTS", "DATA")
_MAX_HEADER_LINES = 64


@dataclass(frozen=True)
class PcdHeader:
    """A PCD header.

    Attributes:
        fields: field names in column order (lower case).
        types: PCD type letters (``F``, ``U``, ``I``) per field (``F`` when not given).
        sizes: bytes per value per field (4 when not given).
        counts: values per field (1 when not given).
        points: number of points (``POINTS``, else ``WIDTH * HEIGHT``).
        width, height: as given (``points`` x 1 when absent).
        data: the ``DATA`` kind.
        n_lines: header line count including the ``DATA`` line (body rows start after it).
    """

    fields: tuple[str, ...]
    types: tuple[str, ...]
    points: int
    width: int
    height: int
    data: str
    n_lines: int
    sizes: tuple[int, ...] = ()
    counts: tuple[int, ...] = ()

    @property
    def row_bytes(self) -> int:
        """Bytes per point in a binary body."""
        return sum(s * c for s, c in zip(self.sizes, self.counts))

    def dtype(self) -> np.dtype:
        """The numpy record type of one point of a binary body."""
        out = []
        for name, t, s, c in zip(self.fields, self.types, self.sizes, self.counts):
            kind = {"F": "f", "U": "u", "I": "i"}.get(t, "f")
            out.append((name, f"<{kind}{s}", (c,)) if c > 1 else (name, f"<{kind}{s}"))
        return np.dtype(out)


def parse_pcd_header(lines, source: str = "<text>", required=("x", "y", "z"),
                     data_kinds=DATA_KINDS) -> PcdHeader:
    """Parse PCD header lines up to and including ``DATA``.

    Args:
        lines: an iterable of header lines (more lines may follow; reading stops at ``DATA``).
        source: name used in errors.
        required: fields the caller needs.
        data_kinds: the ``DATA`` kinds the caller reads.

    Raises:
        InputFileError: no ``DATA`` line, a ``DATA`` kind not in ``data_kinds``, an unknown
            keyword, a ``FIELDS`` line without ``required``, a bad number, or
            ``SIZE``/``TYPE``/``COUNT`` of the wrong length.
    """
    kv: dict[str, list[str]] = {}
    n = 0
    for n, raw in enumerate(lines, start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        key, *vals = line.split()
        key = key.upper()
        if key not in _KEYS:
            raise InputFileError(source, f"bad PCD header: unknown keyword {key!r}", line=n)
        kv[key] = vals
        if key == "DATA":
            break
    else:
        raise InputFileError(source, "bad PCD header: no DATA line")
    data = (kv["DATA"] or [""])[0].lower()
    if data not in data_kinds:
        raise InputFileError(source, f"unsupported PCD DATA {data or '(empty)'!r}: only "
                                     f"{', '.join(data_kinds)} is read", line=n)
    fields = tuple(f.lower() for f in kv.get("FIELDS", []))
    missing = [f for f in required if f not in fields]
    if missing:
        raise InputFileError(source, f"bad PCD header: FIELDS lacks {' '.join(missing)} "
                                     f"(got {' '.join(fields) or 'none'})")
    types = tuple(t.upper() for t in kv.get("TYPE", ["F"] * len(fields)))
    if len(types) != len(fields):
        raise InputFileError(source, f"bad PCD header: {len(types)} TYPE entries for {len(fields)} FIELDS")
    try:
        sizes = tuple(int(v) for v in kv.get("SIZE", ["4"] * len(fields)))
        counts = tuple(int(v) for v in kv.get("COUNT", ["1"] * len(fields)))
        ints = {k: int(kv[k][0]) for k in ("WIDTH", "HEIGHT", "POINTS") if kv.get(k)}
    except ValueError:
        raise InputFileError(source, "bad PCD header: WIDTH/HEIGHT/POINTS/SIZE/COUNT must be integers") from None
    if len(sizes) != len(fields) or len(counts) != len(fields):
        raise InputFileError(source, f"bad PCD header: {len(sizes)} SIZE and {len(counts)} COUNT "
                                     f"entries for {len(fields)} FIELDS")
    if "POINTS" in ints:
        points = ints["POINTS"]
    elif "WIDTH" in ints:
        points = ints["WIDTH"] * ints.get("HEIGHT", 1)
    else:
        raise InputFileError(source, "bad PCD header: neither POINTS nor WIDTH given")
    if points < 0:
        raise InputFileError(source, f"bad PCD header: negative POINTS {points}")
    return PcdHeader(fields=fields, types=types, points=points, width=ints.get("WIDTH", points),
                     height=ints.get("HEIGHT", 1), data=data, n_lines=n, sizes=sizes, counts=counts)


def split_header(raw: bytes) -> tuple[list[str], int]:
    """``(header lines up to DATA, body offset in bytes)`` without touching the body."""
    lines: list[str] = []
    pos = 0
    while len(lines) <= _MAX_HEADER_LINES:
        nl = raw.find(b"\n", pos)
        line = raw[pos:] if nl < 0 else raw[pos:nl]
        lines.append(line.decode("latin-1"))
        pos = len(raw) if nl < 0 else nl + 1
        if line.strip().upper().startswith(b"DATA") or nl < 0:
            break
    return lines, pos


def _find_bad_row(body_lines: list[str], n_values: int, first_lineno: int, source: str) -> InputFileError:
    """The error for the first body line that is not ``n_values`` numbers (slow path)."""
    for k, raw in enumerate(body_lines):
        toks = raw.split()
        if not toks:
            continue
        if len(toks) != n_values:
            return InputFileError(source, f"expected {n_values} values per point, got {len(toks)}",
                                  line=first_lineno + k)
        for t in toks:
            try:
                float(t)
            except ValueError:
                return InputFileError(source, f"not a number: {t!r}", line=first_lineno + k)
    return InputFileError(source, "point data could not be parsed")


def _columns(rows: np.ndarray, header: PcdHeader) -> dict[str, np.ndarray]:
    out, k = {}, 0
    for name, c in zip(header.fields, header.counts):
        out[name] = rows[:, k] if c == 1 else rows[:, k:k + c]
        k += c
    return out


def parse_pcd_body(body: bytes, header: PcdHeader, source: str = "<text>") -> dict[str, np.ndarray]:
    """Decode a PCD body (the bytes after the ``DATA`` line) into per-field arrays.

    Raises:
        InputFileError: truncated or extra data, a row that does not parse (ascii, with its
            line), a corrupt compressed block.
    """
    n = header.points
    if header.data == "ascii":
        nv = sum(header.counts)
        text = body.decode("latin-1")
        try:
            flat = np.fromstring(text, dtype=np.float64, sep=" ") if text.strip() else np.zeros(0)
        except ValueError:
            raise _find_bad_row(text.splitlines(), nv, header.n_lines + 1, source) from None
        if flat.size != n * nv:
            n_rows = sum(1 for ln in text.splitlines() if ln.strip())
            if flat.size % max(nv, 1):
                raise _find_bad_row(text.splitlines(), nv, header.n_lines + 1, source)
            if flat.size < n * nv:
                raise InputFileError(source, f"truncated: POINTS {n} but {n_rows} point rows")
            raise InputFileError(source, f"POINTS {n} but {n_rows} point rows (extra data)")
        return _columns(flat.reshape(-1, nv) if nv else flat.reshape(0, 0), header)
    dt = header.dtype()
    if header.data == "binary":
        need = n * dt.itemsize
        if len(body) < need:
            raise InputFileError(source, f"truncated: binary body has {len(body)} bytes, "
                                         f"{n} points need {need}")
        rec = np.frombuffer(body, dtype=dt, count=n)
        return {name: rec[name] for name in header.fields}
    if len(body) < 8:
        raise InputFileError(source, "truncated: binary_compressed body has no size fields")
    compressed, uncompressed = struct.unpack("<II", body[:8])
    if len(body) - 8 < compressed:
        raise InputFileError(source, f"truncated: compressed body has {len(body) - 8} of {compressed} bytes")
    if uncompressed != n * dt.itemsize:
        raise InputFileError(source, f"binary_compressed size {uncompressed} does not match "
                                     f"{n} points of {dt.itemsize} bytes")
    raw = lzf_decompress(body[8:8 + compressed], uncompressed, source)
    out, off = {}, 0
    for name in header.fields:  # column-major: all of one field, then the next
        sub = dt[name]
        k = int(np.prod(sub.shape)) if sub.shape else 1
        out[name] = np.frombuffer(raw, dtype=sub.base, count=n * k, offset=off).reshape((n,) + sub.shape)
        off += n * sub.itemsize
    return out


def read_pcd_header(path: str | os.PathLike, max_bytes: int = 4096, **kw) -> PcdHeader:
    """Parse only the header of a PCD file (``kw``: :func:`parse_pcd_header`'s).

    Raises:
        InputFileError: unreadable file or a bad header.
    """
    try:
        with open(path, "rb") as fh:
            head = fh.read(max_bytes)
    except OSError as exc:
        raise InputFileError(path, f"cannot read: {exc.strerror or exc}") from None
    return parse_pcd_header(split_header(head)[0], str(path), **kw)


def read_pcd(path: str | os.PathLike, **kw) -> tuple[PcdHeader, dict[str, np.ndarray]]:
    """Read a PCD file: ``(header, {field: values})`` (``kw``: :func:`parse_pcd_header`'s).

    Raises:
        InputFileError: missing, empty, bad header, truncated or corrupt body.
    """
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise InputFileError(p, f"cannot read: {exc.strerror or exc}") from None
    if not raw.strip():
        raise InputFileError(p, "empty file")
    lines, pos = split_header(raw)
    header = parse_pcd_header(lines, str(p), **kw)
    return header, parse_pcd_body(raw[pos:], header, str(p))


def lzf_decompress(data: bytes, size: int, source: str = "<lzf>") -> bytes:
    """Decompress an LZF block (liblzf's format, as PCL writes it) to exactly ``size`` bytes.

    Control byte ``c``: ``c < 32`` copies the next ``c + 1`` literal bytes; otherwise a
    back-reference of length ``(c >> 5) + 2`` (7 means an extra length byte follows) at
    distance ``((c & 31) << 8) + next byte + 1``.

    Raises:
        InputFileError: a corrupt block (a reference before the start, a short output).
    """
    out = bytearray()
    i, n = 0, len(data)
    try:
        while i < n:
            c = data[i]
            i += 1
            if c < 32:
                out += data[i:i + c + 1]
                i += c + 1
                continue
            length = c >> 5
            if length == 7:
                length += data[i]
                i += 1
            ref = len(out) - ((c & 31) << 8) - data[i] - 1
            i += 1
            length += 2
            if ref < 0:
                raise InputFileError(source, "corrupt binary_compressed block (back-reference before the start)")
            if ref + length <= len(out):
                out += out[ref:ref + length]
            else:  # overlapping: the run repeats the last (len - ref) bytes
                chunk = out[ref:]
                while length > 0:
                    piece = chunk[:length]
                    out += piece
                    length -= len(piece)
                    chunk = chunk + piece
    except IndexError:
        raise InputFileError(source, "corrupt binary_compressed block (ends inside a token)") from None
    if len(out) != size:
        raise InputFileError(source, f"corrupt binary_compressed block ({len(out)} of {size} bytes)")
    return bytes(out)


def decode_rgb(values: np.ndarray, pcd_type: str) -> np.ndarray:
    """A PCD ``rgb``/``rgba`` field ``(N,)`` -> ``(N, 3)`` uint8.

    Binary bodies: the 4 stored bytes are ``0x(AA)RRGGBB`` whatever the type. ASCII (float64
    values): ``TYPE U``/``I``: the value is the packed integer ``0xRRGGBB``; ``TYPE F`` (PCL's
    packed float): the float32 bit pattern, read as uint32, is ``0x00RRGGBB``. Some writers print
    the integer value as a float instead (``4.2108e+06``); a float ``>= 1`` with no fraction
    cannot be a packed pattern without alpha (those are below 1.2e-38), so it is read as the
    integer. NaN (a packed pattern with alpha 0xFF, lost in text) reads as black.
    """
    v = np.asarray(values)
    if v.dtype in (np.float32, np.uint32, np.int32):  # binary: the bits themselves
        packed = v.view(np.uint32)
    else:
        col = np.nan_to_num(v.astype(np.float64), nan=0.0, posinf=0.0, neginf=0.0)
        as_int = np.mod(np.floor(np.abs(col)), 2.0**32).astype(np.uint32)
        if pcd_type == "F":
            bits = col.astype(np.float32).view(np.uint32)
            integral = (np.abs(col) >= 1.0) & (col == np.floor(col))
            packed = np.where(integral, as_int, bits)
        else:
            packed = as_int
    return np.stack([(packed >> 16) & 0xFF, (packed >> 8) & 0xFF, packed & 0xFF], axis=1).astype(np.uint8)
