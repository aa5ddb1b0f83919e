"""Household-object classes and axis-aligned object boxes (``grasptk convert objects``).

The class of a scene's object comes from ``z.txt``'s category through a class map
(``datasets/household.yaml``: ``classes``, ``fallback``, ``map`` from category to class). Without
``z.txt`` every object is the single class ``object`` and the manifest carries a warning.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from toolkit.errors import InputFileError

__all__ = ["HouseholdMap", "load_class_map", "mask_box_xyxy", "yolo_detect_line", "parse_detect_line",
           "normalise_category", "DEFAULT_CLASS_MAP", "SINGLE_CLASS"]

#: the shipped class map (``toolkit/configs/household.yaml``; ``datasets/household.yaml`` links to it)
DEFAULT_CLASS_MAP = Path(__file__).resolve().parents[1] / "configs" / "household.yaml"
SINGLE_CLASS = "object"


def normalise_category(name: str) -> str:
    """``" Water_Bottle "`` -> ``"water bottle"``."""
    return " ".join(str(name).replace("_", " ").replace("-", " ").lower().split())


@dataclass(frozen=True)
class HouseholdMap:
    """A category -> class map.

    Attributes:
        classes: class names in id order.
        fallback: class of categories not in ``mapping`` (must be in ``classes``).
        mapping: normalised category -> class name.
    """

    classes: tuple[str, ...]
    fallback: str
    mapping: dict

    def class_of(self, category: str | None) -> tuple[int, bool]:
        """``(class_id, mapped)``; ``mapped`` is False when the fallback was used."""
        name = self.mapping.get(normalise_category(category or ""))
        if name is None:
            return self.classes.index(self.fallback), False
        return self.classes.index(name), True

    @classmethod
    def single(cls) -> HouseholdMap:
        """The one-class map used without ``z.txt``."""
        return cls((SINGLE_CLASS,), SINGLE_CLASS, {})


def load_class_map(path: str | Path | None = None) -> HouseholdMap:
    """Read and check a class-map YAML (default ``datasets/household.yaml``).

    Raises:
        InputFileError: unreadable file, missing keys, a mapped class not in ``classes``.
    """
    p = Path(path) if path else DEFAULT_CLASS_MAP
    try:
        data = yaml.safe_load(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise InputFileError(p, f"cannot read class map ({exc.strerror or exc})") from None
    except yaml.YAMLError as exc:
        raise InputFileError(p, f"not valid YAML: {str(exc).splitlines()[0]}") from None
    if not isinstance(data, dict) or not isinstance(data.get("classes"), list) or not data["classes"]:
        raise InputFileError(p, "a class map needs a non-empty `classes` list")
    classes = tuple(str(c) for c in data["classes"])
    fallback = str(data.get("fallback", classes[-1]))
    if fallback not in classes:
        raise InputFileError(p, f"fallback {fallback!r} is not one of the classes")
    mapping = {}
    for cat, cls in (data.get("map") or {}).items():
        if str(cls) not in classes:
            raise InputFileError(p, f"category {cat!r} maps to unknown class {cls!r}")
        mapping[normalise_category(cat)] = str(cls)
    return HouseholdMap(classes, fallback, mapping)


def mask_box_xyxy(mask: np.ndarray) -> np.ndarray | None:
    """Axis-aligned box around the mask in pixel-edge coordinates: ``(4,)`` ``x0, y0, x1, y1``
    (``x1 = last column + 1``), or None for an empty mask."""
    ys, xs = np.nonzero(mask)
    if len(xs) == 0:
        return None
    return np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], dtype=np.float64)


def yolo_detect_line(class_id: int, xyxy, img_w: int, img_h: int, digits: int = 6) -> str:
    """YOLO detect line ``class cx cy w h`` (normalised) from a pixel ``x0 y0 x1 y1`` box."""
    x0, y0, x1, y1 = (float(v) for v in xyxy)
    vals = [(x0 + x1) / 2 / img_w, (y0 + y1) / 2 / img_h, (x1 - x0) / img_w, (y1 - y0) / img_h]
    vals = [min(max(v, 0.0), 1.0) for v in vals]
    return " ".join([str(int(class_id))] + [f"{v:.{digits}f}" for v in vals])


def parse_detect_line(line: str, img_w: int, img_h: int) -> tuple[int, np.ndarray]:
    """Inverse of :func:`yolo_detect_line`: ``(class_id, (4,) pixel x0 y0 x1 y1)``.

    Raises:
        ValueError: wrong field count or non-numbers.
    """
    parts = line.split()
    if len(parts) != 5:
        raise ValueError(f"detect label line needs 5 fields, got {len(parts)}")
    cls = int(float(parts[0]))
    cx, cy, w, h = (float(p) for p in parts[1:])
    return cls, np.array([(cx - w / 2) * img_w, (cy - h / 2) * img_h, (cx + w / 2) * img_w,
                          (cy + h / 2) * img_h])
