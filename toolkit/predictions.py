"""The predictions file contract: JSON Lines, one object per image, grasps best first.

    {"image": "pcd0100", "grasps": [{"x":..,"y":..,"angle_rad":..,"width":..,"height":..,"score":..}, ...]}

Extra keys (per grasp or per line) are allowed and kept by planners (``branch``, ``contacts``,
``reason``, ``timing_ms`` ...); the metric reads only the six grasp fields. ``plan`` writes this
file, ``eval`` reads it.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from toolkit.errors import InputFileError
from toolkit.geometry import GraspArray
from toolkit.io import atomic_write_text

GRASP_FIELDS = ("x", "y", "angle_rad", "width", "height")


def parse_prediction_line(line: str) -> tuple[str, GraspArray, dict]:
    """Parse one JSON line into ``(image_id, grasps, record)``.

    Raises:
        ValueError: with a message saying what is wrong (the caller adds file and line).
    """
    try:
        rec = json.loads(line)
    except json.JSONDecodeError as exc:
        raise ValueError(f"not JSON ({exc.msg})") from None
    if not isinstance(rec, dict):
        raise ValueError("a line must be a JSON object")
    image = rec.get("image")
    if not isinstance(image, str) or not image:
        raise ValueError('missing "image" (a scene id such as "pcd0100")')
    grasps = rec.get("grasps")
    if not isinstance(grasps, list):
        raise ValueError(f'image {image}: missing "grasps" list')
    rows = []
    for i, g in enumerate(grasps):
        if not isinstance(g, dict):
            raise ValueError(f"image {image}: grasp {i} is not an object")
        row = []
        for key in (*GRASP_FIELDS, "score"):
            if key not in g:
                if key == "score":
                    row.append(0.0)
                    continue
                raise ValueError(f'image {image}: grasp {i} lacks "{key}"')
            v = g[key]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"image {image}: grasp {i} field {key!r} is not a finite number: {v!r}")
            row.append(float(v))
        if row[3] < 0 or row[4] < 0:
            raise ValueError(f"image {image}: grasp {i} has a negative width or height")
        rows.append(row)
    return image, GraspArray(rows) if rows else GraspArray([]), rec


def read_predictions(path: str | Path, known_ids: Iterable[str] | None = None) -> dict[str, GraspArray]:
    """Read a predictions file; every problem is an InputFileError naming the file and line.

    Args:
        path: the JSON Lines file.
        known_ids: when given, an image not among them is an error.

    Returns:
        image id -> GraspArray in file order (the metric ranks by score, stably).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputFileError(path, "predictions file not found") from None
    except UnicodeDecodeError:
        raise InputFileError(path, "not UTF-8 text") from None
    known = set(known_ids) if known_ids is not None else None
    out: dict[str, GraspArray] = {}
    for lineno, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        try:
            image, grasps, _ = parse_prediction_line(line)
        except ValueError as exc:
            raise InputFileError(path, str(exc), line=lineno) from None
        if known is not None and image not in known:
            raise InputFileError(path, f"image {image!r} is not in the dataset", line=lineno)
        if image in out:
            raise InputFileError(path, f"image {image!r} appears twice", line=lineno)
        out[image] = grasps
    return out


def jsonable(v: Any) -> Any:
    """numpy scalars/arrays -> Python values; non-finite floats -> None (JSON has no NaN)."""
    if isinstance(v, dict):
        return {str(k): jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return jsonable(v.tolist())
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def record_line(record: dict) -> str:
    """One predictions line from a record such as :meth:`PlanResult.to_record` returns."""
    return json.dumps(jsonable(record), allow_nan=False)


def write_predictions(path: str | Path, lines: Iterable[str]) -> Path:
    """Write JSON lines atomically."""
    return atomic_write_text(path, "".join(line.rstrip("\n") + "\n" for line in lines))
