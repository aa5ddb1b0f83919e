"""Reading the Cornell Grasping Dataset layout: labels, images, depth, point clouds, objects.

Parse strings here, do IO at the edges: every ``parse_*`` function takes text and a ``source``
name for error messages; the matching ``read_*`` function reads the file and calls it.

Layout (see ``../shared/REFERENCE.md``)::

    ROOT/01/pcd0100r.png       RGB image, 640x480
    ROOT/01/pcd0100d.tiff      float32 range image (|p_mm| / 1000), made by a common script
    ROOT/01/pcd0100.txt        PCD v0.7 ASCII cloud, fields ``x y z rgb index`` (mm)
    ROOT/01/pcd0100cpos.txt    positive rectangles, 4 lines ``x y`` each
    ROOT/01/pcd0100cneg.txt    negative rectangles
    ROOT/z.txt or ROOT/processedData/z.txt               ``image_id object_id category path``
    ROOT/backgrounds/pcdb0002r.png (or pcdb_0002.png)    empty scenes
    ROOT/backgroundMapping.txt (or in backgrounds/)     ``pcd0100r.png pcdb0002r.png``

Scene folders are any two-digit folders under ROOT (``01`` .. ``10``) and/or ROOT itself (a flat
layout). A scene exists when its ``r.png`` or its ``cpos.txt`` exists; every other file is
optional and a missing one reads as ``None``. Image ids are normalised to ``pcd`` + the number
padded to 4 digits (``pcd0100``, ``pcd1034``).

Errors: a file that cannot be parsed or decoded raises :class:`toolkit.errors.InputFileError`
(path, reason, 1-based line where there is one); a root without scenes raises
:class:`toolkit.errors.UserError`.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from toolkit import pcd
from toolkit.errors import InputFileError, UserError
from toolkit.geometry import GraspArray
from toolkit.pcd import PcdHeader

__all__ = [
    "IMAGE_H",
    "IMAGE_W",
    "RectFile",
    "parse_rects",
    "read_rects",
    "read_rgb",
    "read_depth",
    "CornellCloud",
    "PcdHeader",
    "parse_pcd_header",
    "parse_pcd_ascii",
    "read_pcd_header",
    "read_cornell_cloud",
    "format_pcd_ascii",
    "ObjectInfo",
    "parse_z_txt",
    "parse_background_mapping",
    "normalise_image_id",
    "image_number",
    "SceneFiles",
    "Scene",
    "CornellDataset",
]

IMAGE_H = 480
IMAGE_W = 640


# --------------------------------------------------------------------------------------------
# ids


_ID_RE = re.compile(r"^(?:pcd)?(\d+)", re.IGNORECASE)


def normalise_image_id(token) -> str:
    """``100``, ``"0100"``, ``"pcd0100"``, ``"pcd0100r.png"`` -> ``"pcd0100"``.

    Raises:
        ValueError: the token does not start with an image number.
    """
    if isinstance(token, (int, np.integer)):
        return f"pcd{int(token):04d}"
    m = _ID_RE.match(str(token).strip())
    if not m:
        raise ValueError(f"not an image id: {token!r}")
    return f"pcd{int(m.group(1)):04d}"


def image_number(image_id: str) -> int:
    """``"pcd0100"`` -> ``100``."""
    return int(normalise_image_id(image_id)[3:])


# --------------------------------------------------------------------------------------------
# grasp rectangles (cpos / cneg)


@dataclass(frozen=True)
class RectFile:
    """A parsed ``cpos``/``cneg`` file.

    Attributes:
        corners: ``(N, 4, 2)`` float64 pixel corners in Cornell order (p0->p1 = closing
            direction); rectangles holding a NaN are not included.
        dropped_nan: number of rectangles dropped because a coordinate was NaN.
        empty: the file held no coordinate lines at all.
    """

    corners: np.ndarray = field(repr=False)
    dropped_nan: int = 0
    empty: bool = False

    def __len__(self) -> int:
        return len(self.corners)


def _float_or_none(token: str) -> float | None:
    try:
        return float(token)
    except ValueError:
        return None


def parse_rects(text: str, source: str = "<text>") -> RectFile:
    """Parse Cornell rectangle text: 4 lines of ``x y`` per rectangle.

    CRLF line ends, trailing spaces and blank lines are tolerated; an empty text is zero
    rectangles (``empty=True``). A rectangle with any NaN coordinate (``NaN``, ``nan``) is dropped
    and counted in ``dropped_nan`` (Cornell marks missing corners so); an infinite one is an error.

    Args:
        text: the file's content.
        source: name used in errors (the path).

    Returns:
        RectFile with ``corners`` of shape ``(N, 4, 2)`` float64.

    Raises:
        InputFileError: a line without exactly 2 fields, a field that is not a number or is
            infinite, or a number of coordinate lines not divisible by 4 (line = last coordinate
            line).
    """
    values: list[float] = []
    last_line = 0
    for lineno, raw in enumerate(text.splitlines(), start=1):
        fields = raw.split()
        if not fields:
            continue
        if len(fields) != 2:
            raise InputFileError(source, f"expected 2 numbers 'x y', got {len(fields)} fields", line=lineno)
        x, y = _float_or_none(fields[0]), _float_or_none(fields[1])
        if x is None or y is None:
            bad = fields[0] if x is None else fields[1]
            raise InputFileError(source, f"not a number: {bad!r}", line=lineno)
        if math.isinf(x) or math.isinf(y):  # NaN marks a rectangle to drop; infinity is an error
            raise InputFileError(source, f"infinite coordinate: {raw.strip()!r}", line=lineno)
        values += (x, y)
        last_line = lineno
    n_lines = len(values) // 2
    if n_lines % 4:
        raise InputFileError(
            source, f"{n_lines} coordinate lines is not a multiple of 4 (4 corners per rectangle)",
            line=last_line)
    corners = np.asarray(values, dtype=np.float64).reshape(-1, 4, 2)
    keep = ~np.isnan(corners).any(axis=(1, 2))
    corners = np.ascontiguousarray(corners[keep])
    corners.setflags(write=False)
    return RectFile(corners=corners, dropped_nan=int((~keep).sum()), empty=n_lines == 0)


def _read_text(path: str | os.PathLike) -> str:
    try:
        return Path(path).read_bytes().decode("utf-8-sig", errors="replace")  # BOM dropped
    except OSError as exc:
        raise InputFileError(path, f"cannot read: {exc.strerror or exc}") from None


def read_rects(path: str | os.PathLike) -> RectFile:
    """Read and parse a ``cpos``/``cneg`` file (see :func:`parse_rects`)."""
    return parse_rects(_read_text(path), source=str(path))


# --------------------------------------------------------------------------------------------
# images


def read_rgb(path: str | os.PathLike) -> np.ndarray:
    """Read an image as RGB.

    Returns:
        ``(H, W, 3)`` uint8 in RGB channel order (grey images are expanded to 3 channels).

    Raises:
        InputFileError: missing file or an image OpenCV cannot decode.
    """
    import cv2

    try:
        buf = np.fromfile(str(path), dtype=np.uint8)
    except OSError as exc:
        raise InputFileError(path, f"cannot read: {exc.strerror or exc}") from None
    img = cv2.imdecode(buf, cv2.IMREAD_COLOR) if buf.size else None
    if img is None:
        raise InputFileError(path, "not a decodable image")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def read_image_size_wh(path: str | os.PathLike) -> tuple[int, int]:
    """``(width, height)`` of an image file from its header (PNG without decoding; other formats
    are decoded).

    Raises:
        InputFileError: unreadable or not an image.
    """
    try:
        with open(path, "rb") as fh:
            head = fh.read(24)
    except OSError as exc:
        raise InputFileError(path, f"cannot read: {exc.strerror or exc}") from None
    if head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR":
        w, h = int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")
        if w > 0 and h > 0:
            return w, h
        raise InputFileError(path, f"PNG header gives an empty image ({w}x{h})")
    img = read_rgb(path)
    return int(img.shape[1]), int(img.shape[0])


def read_depth(path: str | os.PathLike) -> np.ndarray:
    """Read a ``d.tiff`` depth (range) image.

    Returns:
        ``(H, W)`` float32 (metres in Cornell's common convention: |p_mm| / 1000).

    Raises:
        InputFileError: missing file, not a decodable TIFF, or not a 2D image.
    """
    import logging

    import tifffile

    # tifffile logs what it finds wrong in a corrupt file ("invalid offset to first page") on
    # stderr; the InputFileError below is the one line the user gets
    logging.getLogger("tifffile").setLevel(logging.ERROR)
    try:
        arr = tifffile.imread(str(path))
    except FileNotFoundError:
        raise InputFileError(path, "cannot read: file not found") from None
    except Exception as exc:  # tifffile raises many types for corrupt input
        raise InputFileError(path, f"not a decodable TIFF: {type(exc).__name__}: {exc}") from None
    arr = np.asarray(arr)
    if arr.size == 0:
        raise InputFileError(path, "not a decodable TIFF: no image data")
    if arr.ndim != 2:
        raise InputFileError(path, f"depth must be a 2D image, got shape {arr.shape}")
    if not np.issubdtype(arr.dtype, np.number):
        raise InputFileError(path, f"depth must be numeric, got dtype {arr.dtype}")
    return arr.astype(np.float32, copy=False)


# --------------------------------------------------------------------------------------------
# point clouds (PCD v0.7 ASCII)


@dataclass(frozen=True)
class CornellCloud:
    """A Cornell point cloud.

    Attributes:
        points_mm: ``(N, 3)`` float32 point coordinates in millimetres (the file's frame).
        rgb: ``(N, 3)`` uint8 colours.
        index: ``(N,)`` int64 pixel index ``row * 640 + col`` of each point.
    """

    points_mm: np.ndarray = field(repr=False)
    rgb: np.ndarray = field(repr=False)
    index: np.ndarray = field(repr=False)

    def __post_init__(self) -> None:
        p = np.asarray(self.points_mm, dtype=np.float32).reshape(-1, 3)
        n = len(p)
        c = np.asarray(self.rgb, dtype=np.uint8).reshape(-1, 3) if np.size(self.rgb) else np.zeros((0, 3), np.uint8)
        i = np.asarray(self.index, dtype=np.int64).reshape(-1)
        if len(c) != n or len(i) != n:
            raise ValueError(f"CornellCloud: points {n}, rgb {len(c)}, index {len(i)} must match")
        for name, arr in (("points_mm", p), ("rgb", c), ("index", i)):
            object.__setattr__(self, name, arr)

    def __len__(self) -> int:
        return len(self.points_mm)

    def pixels_rc(self, w: int = IMAGE_W) -> tuple[np.ndarray, np.ndarray]:
        """``(rows, cols)`` int64 arrays ``(N,)`` of each point's pixel: ``divmod(index, w)``."""
        return np.divmod(self.index, w)

    def _scatter(self, values: np.ndarray, h: int, w: int, fill) -> np.ndarray:
        """Place per-point ``values`` ``(N, ...)`` on an ``(h, w, ...)`` grid by ``index``.

        Points whose index falls outside ``[0, h*w)`` are ignored; for repeated indexes the
        last point wins.
        """
        out = np.full((h * w,) + values.shape[1:], fill, dtype=values.dtype)
        ok = (self.index >= 0) & (self.index < h * w)
        out[self.index[ok]] = values[ok]
        return out.reshape((h, w) + values.shape[1:])

    def organized(self, h: int = IMAGE_H, w: int = IMAGE_W) -> np.ndarray:
        """``(h, w, 3)`` float32 points in mm at their pixels, NaN where no point."""
        return self._scatter(self.points_mm, h, w, np.nan)

    def organized_rgb(self, h: int = IMAGE_H, w: int = IMAGE_W) -> np.ndarray:
        """``(h, w, 3)`` uint8 point colours at their pixels, 0 where no point."""
        return self._scatter(self.rgb, h, w, 0)

    def range_image_m(self, h: int = IMAGE_H, w: int = IMAGE_W) -> np.ndarray:
        """``(h, w)`` float32 range image ``|p_mm| / 1000`` (metres), NaN holes (no inpainting).

        This is the value convention of the common Cornell ``d.tiff`` script, before its hole
        inpainting step.
        """
        r = (np.linalg.norm(self.points_mm.astype(np.float64), axis=1) / 1000.0).astype(np.float32)
        return self._scatter(r, h, w, np.nan)


_REQUIRED_FIELDS = ("x", "y", "z", "index")


def parse_pcd_header(lines, source: str = "<text>") -> PcdHeader:
    """Parse the header of a Cornell cloud (:func:`toolkit.pcd.parse_pcd_header`, the one PCD
    reader) and check what a Cornell cloud needs.

    Raises:
        InputFileError: no ``DATA`` line, ``DATA`` other than ``ascii``, an unknown keyword, a
            ``FIELDS`` line without ``x y z index``, ``COUNT`` other than 1, a bad number, or
            ``TYPE`` of the wrong length.
    """
    header = pcd.parse_pcd_header(lines, source, required=_REQUIRED_FIELDS, data_kinds=("ascii",))
    if any(c != 1 for c in header.counts):
        raise InputFileError(source, "bad PCD header: only COUNT 1 per field is supported, got "
                                     f"{' '.join(str(c) for c in header.counts)}")
    return header


def parse_pcd_ascii(text: str | bytes, source: str = "<text>") -> CornellCloud:
    """Parse a PCD v0.7 ASCII Cornell cloud (fields ``x y z rgb index``, any column order).

    Rows with a NaN (or infinite) coordinate are dropped. Parsing is vectorised
    (:func:`toolkit.pcd.parse_pcd_body`): about 0.2 s for 300k points on one core.

    Args:
        text: the file's content (``str`` is encoded as Latin-1).
        source: name used in errors.

    Returns:
        CornellCloud (``rgb`` black when the file has no ``rgb`` field).

    Raises:
        InputFileError: a bad header (see :func:`parse_pcd_header`), a truncated file (fewer
            values than ``POINTS`` rows), extra rows, or a row that does not parse (with its line).
    """
    raw = text.encode("latin-1") if isinstance(text, str) else bytes(text)
    lines, pos = pcd.split_header(raw)
    header = parse_pcd_header(lines, source)
    col = pcd.parse_pcd_body(raw[pos:], header, source)
    xyz = np.column_stack([col["x"], col["y"], col["z"]])
    keep = np.isfinite(xyz).all(axis=1)
    idx_f = col["index"][keep]
    if idx_f.size and (np.isnan(idx_f).any() or (idx_f != np.floor(idx_f)).any()):
        raise InputFileError(source, "index values must be integers")
    if "rgb" in col:
        rgb = pcd.decode_rgb(col["rgb"][keep], header.types[header.fields.index("rgb")])
    else:
        rgb = np.zeros((int(keep.sum()), 3), np.uint8)
    return CornellCloud(points_mm=xyz[keep].astype(np.float32), rgb=rgb, index=idx_f.astype(np.int64))


def read_pcd_header(path: str | os.PathLike, max_bytes: int = 4096) -> PcdHeader:
    """Parse only the header of a PCD file (cheap check used by validation).

    Raises:
        InputFileError: unreadable file or a bad header (see :func:`parse_pcd_header`).
    """
    try:
        with open(path, "rb") as fh:
            head = fh.read(max_bytes)
    except OSError as exc:
        raise InputFileError(path, f"cannot read: {exc.strerror or exc}") from None
    return parse_pcd_header(pcd.split_header(head)[0], str(path))


def read_cornell_cloud(path: str | os.PathLike) -> CornellCloud:
    """Read and parse a Cornell ``pcdXXXX.txt`` cloud (see :func:`parse_pcd_ascii`)."""
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise InputFileError(path, f"cannot read: {exc.strerror or exc}") from None
    return parse_pcd_ascii(data, source=str(path))


def format_pcd_ascii(points_mm, rgb=None, index=None, decimals: int = 3) -> str:
    """Write a cloud as Cornell-style PCD v0.7 ASCII text (fields ``x y z rgb index``).

    Byte-deterministic: coordinates in fixed-point with ``decimals`` digits, ``rgb`` as the PCL
    packed float printed with 9 significant digits (exact float32 round trip), ``index`` as an
    integer; ``\\n`` line ends (see :mod:`toolkit.cornell.pcd_text`).

    Args:
        points_mm: ``(N, 3)`` coordinates in mm.
        rgb: ``(N, 3)`` uint8 colours (black when None).
        index: ``(N,)`` pixel indexes ``row * 640 + col`` (``0..N-1`` when None).
        decimals: digits after the point for coordinates.

    Returns:
        The file content.
    """
    from toolkit.cornell.pcd_text import format_pcd_ascii_bytes

    p = np.asarray(points_mm, dtype=np.float32).reshape(-1, 3)
    n = len(p)
    c = np.zeros((n, 3), np.uint8) if rgb is None else np.asarray(rgb, dtype=np.uint8).reshape(-1, 3)
    idx = np.arange(n, dtype=np.int64) if index is None else np.asarray(index, dtype=np.int64).reshape(-1)
    if len(c) != n or len(idx) != n:
        raise ValueError(f"format_pcd_ascii: points {n}, rgb {len(c)}, index {len(idx)} must match")
    return format_pcd_ascii_bytes(p, c, idx, decimals).decode("ascii")


# --------------------------------------------------------------------------------------------
# z.txt (objects) and background mapping


@dataclass(frozen=True)
class ObjectInfo:
    """The object photographed in an image: ``object_id`` (int) and its ``category``."""

    object_id: int
    category: str


def _report(problems: list | None, err: InputFileError) -> None:
    if problems is None:
        raise err
    problems.append(err)


def parse_z_txt(text: str, source: str = "<text>", warnings: list[str] | None = None,
                problems: list[InputFileError] | None = None) -> dict[str, ObjectInfo]:
    """Parse Cornell's ``z.txt``: ``image_id object_id category [path]`` per line.

    ``image_id`` may be written ``100``, ``0100`` or ``pcd0100``. Blank lines and repeated
    identical lines are tolerated; a contradictory repeat keeps the first mapping and appends a
    warning to ``warnings``.

    Args:
        text: the file's content.
        source: name used in errors and warnings.
        warnings: list that receives one message per contradictory duplicate (ignored if None).
        problems: when given, bad lines are appended here and skipped instead of raising.

    Returns:
        ``{image_id "pcd0100": ObjectInfo}`` in file order.

    Raises:
        InputFileError: (when ``problems`` is None) a line with fewer than 3 fields, or an image
            or object id that is not a number.
    """
    out: dict[str, ObjectInfo] = {}
    for lineno, raw in enumerate(text.splitlines(), start=1):
        f = raw.split()
        if not f:
            continue
        if len(f) < 3:
            _report(problems, InputFileError(source, f"expected 'image_id object_id category', got {len(f)} fields", line=lineno))
            continue
        try:
            image_id = normalise_image_id(f[0])
            info = ObjectInfo(int(f[1]), f[2])
        except ValueError:
            _report(problems, InputFileError(source, f"bad image or object id in {raw.strip()!r}", line=lineno))
            continue
        old = out.get(image_id)
        if old is None:
            out[image_id] = info
        elif old != info and warnings is not None:
            warnings.append(f"{source}:{lineno}: {image_id} listed again as object {info.object_id} "
                            f"({info.category}); kept object {old.object_id} ({old.category})")
    return out


_BG_RE = re.compile(r"^(?:pcdb)?_?(\d+)", re.IGNORECASE)


def background_number(token: str) -> int:
    """``"pcdb0002r.png"``, ``"pcdb_0002.png"``, ``"0002"`` -> ``2``.

    Raises:
        ValueError: no number where the background number should be.
    """
    m = _BG_RE.match(Path(str(token).strip()).name)
    if not m:
        raise ValueError(f"not a background name: {token!r}")
    return int(m.group(1))


def parse_background_mapping(text: str, source: str = "<text>",
                             problems: list[InputFileError] | None = None) -> dict[str, int]:
    """Parse ``backgroundMapping.txt``: ``pcd0100r.png pcdb0002r.png`` per line.

    Both names may come with or without prefix and suffix (``pcd0100``, ``0100``,
    ``pcdb_0002.png``, ``0002``). Blank lines are skipped; a repeated image keeps its first entry.

    Returns:
        ``{image_id: background number}``.

    Raises:
        InputFileError: (when ``problems`` is None) a line that is not two names with numbers.
    """
    out: dict[str, int] = {}
    for lineno, raw in enumerate(text.splitlines(), start=1):
        f = raw.split()
        if not f:
            continue
        try:
            if len(f) < 2:
                raise ValueError
            image_id, bg = normalise_image_id(f[0]), background_number(f[1])
        except ValueError:
            _report(problems, InputFileError(source, f"expected 'pcdXXXXr.png pcdbYYYYr.png', got {raw.strip()!r}", line=lineno))
            continue
        out.setdefault(image_id, bg)
    return out


# --------------------------------------------------------------------------------------------
# scenes and the dataset


@dataclass(frozen=True)
class SceneFiles:
    """Paths of one scene's files; ``None`` for each file that is absent."""

    id: str
    rgb: Path | None = None
    depth: Path | None = None
    cloud: Path | None = None
    cpos: Path | None = None
    cneg: Path | None = None
    background: Path | None = None


_EMPTY_CORNERS = np.zeros((0, 4, 2))
_EMPTY_CORNERS.setflags(write=False)


class Scene:
    """One Cornell scene; every loader reads its file on call (labels are cached).

    Pickling carries only the paths and the object info, so scenes travel cheaply to worker
    processes.

    Attributes:
        id: normalised image id (``pcd0100``).
        files: the scene's :class:`SceneFiles`.
        object: :class:`ObjectInfo` from ``z.txt``, or None.
    """

    __slots__ = ("files", "object", "_rects", "_size_wh")

    #: what ``d.tiff`` holds: the range |p| from the robot frame's origin (not z), see CAMERA.md
    depth_kind = "range"

    def __init__(self, files: SceneFiles, object: ObjectInfo | None = None) -> None:
        self.files = files
        self.object = object
        self._rects: dict[str, RectFile] = {}
        self._size_wh: tuple[int, int] | None = None

    def __getstate__(self):
        return {"files": self.files, "object": self.object}

    def __setstate__(self, state) -> None:
        self.files = state["files"]
        self.object = state["object"]
        self._rects = {}
        self._size_wh = None

    def input_paths(self) -> list[Path | None]:
        """The files this scene is read from (None where absent): :class:`SceneFiles`' paths;
        a layout whose scenes read more (a mask, a grasps file) adds them."""
        f = self.files
        return [f.rgb, f.depth, f.cloud, f.cpos, f.cneg, f.background]

    def positives_path(self) -> Path | None:
        """The file the positive grasps come from (``cpos``), or None."""
        return self.files.cpos

    def input_facts(self) -> dict:
        """What the scene knows besides its files (the object from ``z.txt``); a layout adds
        its own (a camera, a depth convention)."""
        o = self.object
        return {"object": None if o is None else [o.object_id, o.category]}

    def inputs_digest(self) -> str:
        """Digest of :meth:`input_paths` (:func:`toolkit.io.files_digest`) and
        :meth:`input_facts`: what a resumed run checks before it reuses an earlier result for
        this scene."""
        from toolkit.io import files_digest, json_digest

        return json_digest([files_digest(self.input_paths()), self.input_facts()])

    @property
    def image_size_wh(self) -> tuple[int, int]:
        """``(width, height)`` px from ``r.png``'s header, else ``d.tiff``'s shape, else Cornell's
        640 x 480 (the only place that size is assumed)."""
        if self._size_wh is None:
            if self.files.rgb is not None:
                self._size_wh = read_image_size_wh(self.files.rgb)
            elif self.files.depth is not None:
                h, w = self.depth().shape
                self._size_wh = (int(w), int(h))
            else:
                self._size_wh = (IMAGE_W, IMAGE_H)
        return self._size_wh

    @property
    def camera(self):
        """Cornell publishes no intrinsics: None (planners use the documented approximation)."""
        return None

    def mask(self) -> np.ndarray | None:
        """Cornell has no object masks: None (see :mod:`toolkit.segment`)."""
        return None

    def __repr__(self) -> str:
        return f"Scene({self.id!r})"

    @property
    def id(self) -> str:
        return self.files.id

    # labels
    def rects(self, kind: str) -> RectFile | None:
        """The parsed ``cpos`` or ``cneg`` file (cached), or None when absent."""
        if kind not in ("cpos", "cneg"):
            raise ValueError(f"kind must be 'cpos' or 'cneg', got {kind!r}")
        if kind not in self._rects:
            path = getattr(self.files, kind)
            if path is None:
                return None
            self._rects[kind] = read_rects(path)
        return self._rects[kind]

    def positive_corners(self) -> np.ndarray:
        """``(N, 4, 2)`` float64 positive corners (read-only; empty when no cpos file)."""
        r = self.rects("cpos")
        return _EMPTY_CORNERS if r is None else r.corners

    def negative_corners(self) -> np.ndarray:
        """``(N, 4, 2)`` float64 negative corners (read-only; empty when no cneg file)."""
        r = self.rects("cneg")
        return _EMPTY_CORNERS if r is None else r.corners

    def positives(self) -> GraspArray:
        """Positive rectangles as a GraspArray (NaN rectangles dropped)."""
        return GraspArray.from_corners(self.positive_corners())

    def negatives(self) -> GraspArray:
        """Negative rectangles as a GraspArray (NaN rectangles dropped)."""
        return GraspArray.from_corners(self.negative_corners())

    # images
    def rgb(self) -> np.ndarray | None:
        """``(H, W, 3)`` uint8 RGB, or None when there is no ``r.png``."""
        return None if self.files.rgb is None else read_rgb(self.files.rgb)

    def depth(self) -> np.ndarray | None:
        """``(H, W)`` float32 from ``d.tiff`` (range in metres), or None."""
        return None if self.files.depth is None else read_depth(self.files.depth)

    def cloud(self) -> CornellCloud | None:
        """The ``.txt`` point cloud, or None."""
        return None if self.files.cloud is None else read_cornell_cloud(self.files.cloud)

    def depth_or_derived(self, h: int | None = None, w: int | None = None) -> np.ndarray | None:
        """``d.tiff`` if present, else the cloud's range image (NaN holes), else None.

        Args:
            h, w: size of the derived image (default: :attr:`image_size_wh`).

        Returns:
            ``(h, w)`` float32 metres or None.
        """
        if self.files.depth is not None:
            return self.depth()
        cloud = self.cloud()
        if cloud is None:
            return None
        size_w, size_h = self.image_size_wh
        return cloud.range_image_m(h or size_h, w or size_w)

    def background_rgb(self) -> np.ndarray | None:
        """The mapped empty-scene image ``(H, W, 3)`` uint8 RGB, or None."""
        return None if self.files.background is None else read_rgb(self.files.background)


_SCENE_FILE_RE = re.compile(r"^pcd(\d+)(r\.png|d\.tiff?|cpos\.txt|cneg\.txt|\.txt)$")
_SUFFIX_KIND = {"r.png": "rgb", "d.tiff": "depth", "d.tif": "depth", ".txt": "cloud",
                "cpos.txt": "cpos", "cneg.txt": "cneg"}
_FOLDER_RE = re.compile(r"^\d\d$")
_BG_FILE_RE = re.compile(r"^pcdb_?(\d+)(?:r)?\.png$", re.IGNORECASE)


def _scan_scene_files(folder: Path, found: dict[str, dict[str, Path]], warnings: list[str]) -> None:
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return
    for e in entries:
        m = _SCENE_FILE_RE.match(e.name)
        if not m or not e.is_file():
            continue
        image_id = f"pcd{int(m.group(1)):04d}"
        kind = _SUFFIX_KIND[m.group(2)]
        slot = found.setdefault(image_id, {})
        path = Path(e.path)
        if kind in slot and slot[kind] != path:
            warnings.append(f"{image_id}: {kind} found twice ({slot[kind]} and {path}); using the first")
            continue
        slot[kind] = path


class CornellDataset:
    """An indexed Cornell root (folders ``01``..``10`` and/or flat).

    Construction only lists folders; ``z.txt`` and the background mapping are parsed on first
    use. Problems with those two files do not stop scene access: bad lines are skipped and
    listed in :attr:`problems`; contradictory ``z.txt`` repeats are listed in :attr:`warnings`.

    Attributes:
        root: the root folder.
        ids: sorted image ids (``["pcd0100", ...]``, by number).
        z_path: the ``z.txt`` found, or None.
        mapping_path: the ``backgroundMapping.txt`` found, or None.
        warnings: messages about duplicates and fallbacks (strings).
        problems: :class:`InputFileError` for bad lines in ``z.txt``/mapping, missing backgrounds.

    Raises:
        UserError: the root does not exist, is not a folder, or holds no scene.
    """

    layout = "cornell"

    def __init__(self, root: str | os.PathLike) -> None:
        self.root = Path(root)
        if not self.root.exists():
            raise UserError(f"{self.root}: Cornell root does not exist")
        if not self.root.is_dir():
            raise UserError(f"{self.root}: Cornell root is not a folder")
        self.warnings: list[str] = []
        self.problems: list[InputFileError] = []
        found: dict[str, dict[str, Path]] = {}
        _scan_scene_files(self.root, found, self.warnings)
        for sub in sorted(p for p in self.root.iterdir() if p.is_dir() and _FOLDER_RE.match(p.name)):
            _scan_scene_files(sub, found, self.warnings)
        self._files_by_id = {k: v for k, v in found.items() if "rgb" in v or "cpos" in v}
        if not self._files_by_id:
            raise UserError(f"{self.root}: no Cornell scenes found (expected pcdXXXXr.png or "
                            "pcdXXXXcpos.txt in ROOT or in two-digit folders like ROOT/01)")
        self.ids: list[str] = sorted(self._files_by_id, key=image_number)
        self.z_path = next((p for p in (self.root / "z.txt", self.root / "processedData" / "z.txt")
                            if p.is_file()), None)
        self.mapping_path = next((p for p in (self.root / "backgroundMapping.txt",
                                              self.root / "backgrounds" / "backgroundMapping.txt")
                                  if p.is_file()), None)
        self._objects: dict[str, ObjectInfo] | None = None
        self._backgrounds: dict[str, Path] | None = None

    def __len__(self) -> int:
        return len(self.ids)

    def __contains__(self, image_id) -> bool:
        try:
            return normalise_image_id(image_id) in self._files_by_id
        except ValueError:
            return False

    def __iter__(self):
        return (self.scene(i) for i in self.ids)

    def __repr__(self) -> str:
        return f"CornellDataset({str(self.root)!r}, {len(self)} scenes)"

    @property
    def objects(self) -> dict[str, ObjectInfo] | None:
        """``{image_id: ObjectInfo}`` from ``z.txt`` (only ids in this dataset), or None."""
        if self.z_path is None:
            return None
        if self._objects is None:
            parsed = parse_z_txt(self._read_or_report(self.z_path), str(self.z_path), self.warnings,
                                 self.problems)
            self._objects = {k: v for k, v in parsed.items() if k in self._files_by_id}
        return self._objects

    def _read_or_report(self, path: Path) -> str:
        """A side file's text; an unreadable one is listed in :attr:`problems` and reads as ''."""
        try:
            return _read_text(path)
        except InputFileError as err:
            self.problems.append(err)
            return ""

    def _background_paths(self) -> dict[str, Path]:
        if self._backgrounds is None:
            self._backgrounds = {}
            if self.mapping_path is not None:
                by_number: dict[int, Path] = {}
                bg_dir = self.root / "backgrounds"
                if bg_dir.is_dir():
                    for p in sorted(bg_dir.iterdir()):
                        m = _BG_FILE_RE.match(p.name)
                        if m:
                            by_number.setdefault(int(m.group(1)), p)
                mapping = parse_background_mapping(self._read_or_report(self.mapping_path),
                                                   str(self.mapping_path), self.problems)
                for image_id, number in mapping.items():
                    if number in by_number:
                        self._backgrounds[image_id] = by_number[number]
                    elif image_id in self._files_by_id:
                        self.problems.append(InputFileError(
                            self.mapping_path, f"{image_id}: background {number} not found in {bg_dir}"))
        return self._backgrounds

    def files(self, image_id) -> SceneFiles:
        """The :class:`SceneFiles` of one scene.

        Raises:
            UserError: unknown image id.
        """
        key = self._key(image_id)
        f = self._files_by_id[key]
        return SceneFiles(id=key, rgb=f.get("rgb"), depth=f.get("depth"), cloud=f.get("cloud"),
                          cpos=f.get("cpos"), cneg=f.get("cneg"),
                          background=self._background_paths().get(key))

    def scene(self, image_id) -> Scene:
        """A lazy :class:`Scene` for ``image_id`` (``pcd0100``, ``0100`` or ``100``).

        Raises:
            UserError: unknown image id.
        """
        files = self.files(image_id)
        objects = self.objects
        return Scene(files, None if objects is None else objects.get(files.id))

    def _key(self, image_id) -> str:
        try:
            key = normalise_image_id(image_id)
        except ValueError:
            key = None
        if key not in self._files_by_id:
            raise UserError(f"{self.root}: no scene {image_id!r} (ids {self.ids[0]}..{self.ids[-1]})")
        return key

