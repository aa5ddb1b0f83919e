"""Atomic output writing: every file the toolkit writes goes through here (temp file + rename)."""

from __future__ import annotations

import glob
import hashlib
import json
import os
import tempfile
from pathlib import Path


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` via a temp file in the same folder and ``os.replace``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; outputs are ordinary readable files
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | os.PathLike, obj, indent: int | None = 2) -> Path:
    """JSON with sorted keys off (insertion order kept), ``allow_nan=False`` (NaN is a bug)."""
    return atomic_write_text(path, json.dumps(obj, indent=indent, allow_nan=False) + "\n")


def json_digest(obj) -> str:
    """Short digest (16 hex digits of SHA-256) of ``obj`` as sorted-key JSON: what a resumed run
    compares to decide that earlier outputs were made the same way."""
    text = json.dumps(obj, sort_keys=True, default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def files_digest(paths) -> str:
    """Short digest of files' identities: each path resolved, with its size and modification
    time (ns), or None for an absent one. A resumed run compares it with the one it stored, so an
    edited, replaced or removed input (or another root's) is done again, not reused."""
    rows = []
    for p in paths:
        if p is None:
            rows.append(None)
            continue
        q = Path(p)
        try:
            st = q.stat()
            rows.append([str(q.resolve()), st.st_size, st.st_mtime_ns])
        except OSError:
            rows.append([str(q), None, None])
    return json_digest(rows)


def atomic_write_image(path: str | os.PathLike, image) -> Path:
    """Encode ``image`` (H, W[, 3] uint8, BGR as OpenCV) by the path's suffix and write atomically."""
    import cv2

    path = Path(path)
    ok, buf = cv2.imencode(path.suffix or ".png", image)
    if not ok:
        raise OSError(f"could not encode image for {path}")
    return atomic_write_bytes(path, buf.tobytes())


#: the names :func:`atomic_write_bytes` gives its temporary files: ``.<name>.<random>.tmp``
TEMP_GLOB = ".*.tmp"


def remove_stray_temporaries(folder: str | os.PathLike) -> int:
    """Delete the temporary files a killed run left under ``folder`` (recursively), those named
    like :func:`atomic_write_bytes`'s (``.<name>.<random>.tmp``); a resumed run calls this first.

    Returns:
        How many files were removed.
    """
    root = Path(folder)
    if not root.is_dir():
        return 0
    n = 0
    for p in root.rglob(TEMP_GLOB):
        if p.is_file() and not p.is_symlink():
            p.unlink(missing_ok=True)
            n += 1
    return n


def remove_stray_temporaries_of(*paths: str | os.PathLike) -> int:
    """Delete the temporary files a killed run left while writing these files (``.<name>.*.tmp``
    beside each), and nothing else in their folders."""
    n = 0
    for path in map(Path, paths):
        if path.parent.is_dir():
            for p in path.parent.glob(f".{glob.escape(path.name)}.*.tmp"):
                if p.is_file() and not p.is_symlink():
                    p.unlink(missing_ok=True)
                    n += 1
    return n

