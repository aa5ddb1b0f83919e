"""Human review of label datasets: overlays, a contact sheet, CVAT round trip, DOTA lines.

CVAT ("CVAT for images 1.1" XML)
--------------------------------
``grasptk convert export-cvat --dataset DIR --out annotations.xml`` writes one ``<image>`` per
labelled image (``name`` = the path under ``images/``, e.g. ``train/pcd0100.png``) and one
``<box>`` per label: ``xtl ytl xbr ybr`` is the box before rotation (centre +- w/2, h/2, in
pixels) and ``rotation`` the clockwise turn in degrees about its centre, which is the toolkit's
``angle_rad`` (positive = clockwise on screen, y down) in degrees, in ``[0, 360)``. Detect
datasets (objects) have ``rotation="0"``.

To review in CVAT: create a task with the dataset's labels (names as in ``data.yaml``; CVAT's
"Raw" label editor takes ``[{"name": "edge"}, {"name": "corner"}]``), upload the files of
``DIR/images/`` keeping the sub-folders (a zip of ``train/``, ``val/``, ``test/``), then
*Actions -> Upload annotations -> CVAT 1.1* with ``annotations.xml``. Correct the boxes, then
*Actions -> Export task dataset -> CVAT for images 1.1* and bring them back with
``grasptk convert import-cvat --dataset DIR --xml annotations.xml``: the named images' label
files are rewritten atomically (OBB datasets get the rotated corners, detect datasets the
axis-aligned hull), and ``manifest.json`` records the correction (file, time, images, boxes)
and per scene ``corrected: true`` with new counts.

Grasp datasets: a box's ``w`` side (along ``rotation``) is the closing direction as written on
export; after editing in CVAT, the class (``grasp``/``grasp_short``) still decides which side is
the opening when the labels are used (see :mod:`toolkit.labels.grasps`).

DOTA
----
``--format dota`` adds ``labelTxt/<part>/<id>.txt`` with ``x1 y1 x2 y2 x3 y3 x4 y4 class
difficult`` in pixels (difficult = 0), the format yolov5_obb and mmrotate read.
"""

from __future__ import annotations

import math
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import cv2
import numpy as np
import yaml

from toolkit.errors import InputFileError, UserError
from toolkit.geometry import OrientedBox, format_obb_line, parse_obb_line, rect_to_corners
from toolkit.io import atomic_write_image, atomic_write_json, atomic_write_text

__all__ = ["draw_overlay", "contact_sheet", "dota_line", "export_cvat", "import_cvat",
           "read_dataset_labels"]

# BGR colours per class name (others cycle through a palette)
_COLOURS = {"edge": (60, 200, 60), "corner": (0, 140, 255), "grasp": (255, 80, 40),
            "grasp_short": (200, 40, 200), "object": (40, 200, 255)}
_PALETTE = [(60, 200, 60), (0, 140, 255), (255, 80, 40), (200, 40, 200), (40, 200, 255),
            (0, 0, 230), (230, 230, 0), (120, 60, 0)]


def _colour(name: str) -> tuple[int, int, int]:
    if name in _COLOURS:
        return _COLOURS[name]
    return _PALETTE[sum(map(ord, name)) % len(_PALETTE)]


def draw_overlay(rgb: np.ndarray, items: list[tuple[str, np.ndarray]], mask: np.ndarray | None = None,
                 title: str = "") -> np.ndarray:
    """Labels drawn on the image.

    Args:
        rgb: ``(H, W, 3)`` uint8 RGB.
        items: ``(class_name, (4, 2) pixel corners)`` per label; the first side (p0 -> p1) is
            drawn thicker (the closing direction of a grasp, the direction of an edge).
        mask: optional ``(H, W)`` bool object mask, outlined in white.
        title: text in the top-left corner.

    Returns:
        ``(H, W, 3)`` uint8 BGR (ready for ``cv2.imwrite``).
    """
    from toolkit.viz.draw import caption, draw_rectangles, outline_mask

    img = np.ascontiguousarray(rgb[..., ::-1]).copy()
    if mask is not None:
        outline_mask(img, mask)
    for name, corners in items:
        draw_rectangles(img, corners, _colour(name), 1)
    return caption(img, title)


def contact_sheet(paths: list[Path], out: Path, thumb_px: int = 240, cols: int = 6,
                  rois: list[tuple[float, float, float, float] | None] | None = None) -> Path | None:
    """Tile overlay images into one PNG, ``cols`` per row, each ``thumb_px`` wide (4:3 tiles).

    Args:
        paths: overlay images.
        out: the sheet's path.
        thumb_px: tile width.
        cols: tiles per row.
        rois: per image an ``x0, y0, x1, y1`` region to show (grown to 4:3 and by 40 %, at least
            a quarter of the image), or None for the whole image; labels stay readable when the
            object is small.

    Returns:
        The written path, or None when no image could be read.
    """
    from toolkit.viz.sheet import crop_around, tile

    thumbs = []
    for k, p in enumerate(paths):
        im = cv2.imread(str(p), cv2.IMREAD_COLOR)
        if im is None:
            continue
        roi = rois[k] if rois is not None and k < len(rois) else None
        thumbs.append(crop_around(im, roi) if roi is not None else im)
    sheet = tile(thumbs, cols, (thumb_px, int(round(thumb_px * 3 / 4))))
    return None if sheet is None else atomic_write_image(out, sheet)


def dota_line(corners_px, class_name: str, difficult: int = 0) -> str:
    """``x1 y1 x2 y2 x3 y3 x4 y4 class difficult`` in pixels (2 decimals)."""
    c = np.asarray(corners_px, dtype=np.float64).reshape(-1)
    return " ".join(f"{v:.2f}" for v in c) + f" {class_name.replace(' ', '_')} {int(difficult)}"


# --------------------------------------------------------------------------------------------
# dataset access


def _dataset_info(dataset: Path) -> tuple[list[str], str]:
    """``(names, label kind 'obb' | 'detect')`` from data.yaml and manifest.json."""
    import json

    try:
        data = yaml.safe_load((dataset / "data.yaml").read_text(encoding="utf-8"))
    except OSError:
        raise UserError(f"{dataset}: no data.yaml (not a converted dataset)") from None
    names_raw = data.get("names") or {}
    names = [names_raw[k] for k in sorted(names_raw)] if isinstance(names_raw, dict) else list(names_raw)
    try:
        manifest = json.loads((dataset / "manifest.json").read_text(encoding="utf-8"))
        kind = manifest.get("source", {}).get("kind", "edges")
    except (OSError, ValueError):
        kind = "edges"
    return names, "detect" if kind == "objects" else "obb"


def _image_size(path: Path) -> tuple[int, int]:
    im = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if im is None:
        raise InputFileError(path, "cannot decode image")
    return im.shape[1], im.shape[0]


def read_dataset_labels(dataset: str | Path) -> list[dict]:
    """Every labelled image of a dataset: ``{"name", "image", "label", "width", "height", "boxes":
    [OrientedBox]}`` (``name`` relative to ``images/``, sorted)."""
    from toolkit.labels.objects import parse_detect_line

    dataset = Path(dataset)
    names, kind = _dataset_info(dataset)
    out = []
    for label in sorted((dataset / "labels").glob("*/*.txt")):
        part = label.parent.name
        image = dataset / "images" / part / f"{label.stem}.png"
        if not image.is_file():
            continue
        w, h = _image_size(image)
        boxes = []
        for k, line in enumerate(label.read_text(encoding="utf-8").splitlines(), 1):
            if not line.strip():
                continue
            try:
                if kind == "detect":
                    cls, (x0, y0, x1, y1) = parse_detect_line(line, w, h)
                    box = OrientedBox((x0 + x1) / 2, (y0 + y1) / 2, x1 - x0, y1 - y0, 0.0, cls)
                else:
                    cls, corners = parse_obb_line(line, w, h)
                    box = OrientedBox.from_corners(corners, class_id=cls)
            except ValueError as exc:
                raise InputFileError(label, str(exc), line=k) from None
            name = names[cls] if cls < len(names) else str(cls)
            boxes.append(OrientedBox(box.cx, box.cy, box.w, box.h, box.angle_rad, cls, 1.0, name))
        out.append({"name": f"{part}/{image.name}", "image": image, "label": label, "width": w,
                    "height": h, "boxes": boxes})
    return out


# --------------------------------------------------------------------------------------------
# CVAT


def _cvat_box(b: OrientedBox) -> dict[str, str]:
    deg = math.degrees(b.angle_rad) % 360.0
    return {"label": b.class_name, "source": "manual", "occluded": "0",
            "xtl": f"{b.cx - b.w / 2:.3f}", "ytl": f"{b.cy - b.h / 2:.3f}",
            "xbr": f"{b.cx + b.w / 2:.3f}", "ybr": f"{b.cy + b.h / 2:.3f}",
            "rotation": f"{deg:.4f}", "z_order": "0"}


def export_cvat(dataset: str | Path, out_xml: str | Path) -> dict:
    """Write the dataset's labels as CVAT for images 1.1 XML (module docstring).

    Returns:
        ``{"images": n, "boxes": m, "path": str}``.
    """
    dataset = Path(dataset)
    names, _ = _dataset_info(dataset)
    entries = read_dataset_labels(dataset)
    root = ET.Element("annotations")
    ET.SubElement(root, "version").text = "1.1"
    meta = ET.SubElement(root, "meta")
    task = ET.SubElement(meta, "task")
    ET.SubElement(task, "name").text = dataset.name
    ET.SubElement(task, "size").text = str(len(entries))
    labels = ET.SubElement(task, "labels")
    for n in names:
        lab = ET.SubElement(labels, "label")
        ET.SubElement(lab, "name").text = n
        ET.SubElement(lab, "type").text = "rectangle"
        ET.SubElement(lab, "attributes")
    n_boxes = 0
    for k, e in enumerate(entries):
        im = ET.SubElement(root, "image", {"id": str(k), "name": e["name"], "width": str(e["width"]),
                                           "height": str(e["height"])})
        for b in e["boxes"]:
            ET.SubElement(im, "box", _cvat_box(b))
            n_boxes += 1
    ET.indent(root)
    xml = '<?xml version="1.0" encoding="utf-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
    atomic_write_text(out_xml, xml)
    return {"images": len(entries), "boxes": n_boxes, "path": str(out_xml)}


def _parse_cvat(xml_path: Path) -> list[tuple[str, list[tuple[str, OrientedBox]]]]:
    try:
        tree = ET.parse(xml_path)
    except OSError as exc:
        raise InputFileError(xml_path, f"cannot read ({exc.strerror or exc})") from None
    except ET.ParseError as exc:
        raise InputFileError(xml_path, f"not valid XML: {exc}") from None
    out = []
    for im in tree.getroot().iter("image"):
        name = im.get("name")
        if not name:
            raise InputFileError(xml_path, "an <image> has no name")
        boxes = []
        for bx in im.iter("box"):
            try:
                xtl, ytl, xbr, ybr = (float(bx.get(k)) for k in ("xtl", "ytl", "xbr", "ybr"))
                rot = float(bx.get("rotation", "0") or 0.0)
            except (TypeError, ValueError):
                raise InputFileError(xml_path, f"image {name}: a <box> has a missing or bad coordinate") from None
            label = bx.get("label") or ""
            boxes.append((label, OrientedBox((xtl + xbr) / 2, (ytl + ybr) / 2, abs(xbr - xtl), abs(ybr - ytl),
                                             math.radians(rot), 0, 1.0, label)))
        out.append((name, boxes))
    return out


def import_cvat(dataset: str | Path, xml_path: str | Path) -> dict:
    """Rewrite label files from a CVAT for images 1.1 XML (module docstring).

    Returns:
        The correction entry added to the manifest.

    Raises:
        InputFileError: unreadable XML, an unknown label name or image.
    """
    import json

    from toolkit.labels.objects import yolo_detect_line

    dataset, xml_path = Path(dataset), Path(xml_path)
    names, kind = _dataset_info(dataset)
    ids = {n: i for i, n in enumerate(names)}
    parsed = _parse_cvat(xml_path)
    updates = []
    for name, boxes in parsed:
        parts = Path(name).parts
        if len(parts) < 2:
            raise InputFileError(xml_path, f"image name {name!r} is not <part>/<file>.png")
        part, stem = parts[-2], Path(parts[-1]).stem
        image = dataset / "images" / part / f"{stem}.png"
        if not image.is_file():
            raise InputFileError(xml_path, f"image {name!r} is not in {dataset / 'images'}")
        w, h = _image_size(image)
        lines, counts = [], {}
        for label, b in boxes:
            if label not in ids:
                raise InputFileError(xml_path, f"image {name}: unknown label {label!r}; valid: {', '.join(names)}")
            corners = rect_to_corners(b.cx, b.cy, b.angle_rad, b.w, b.h)
            if kind == "detect":
                x0, y0 = corners.min(axis=0)
                x1, y1 = corners.max(axis=0)
                lines.append(yolo_detect_line(ids[label], (x0, y0, x1, y1), w, h))
            else:
                lines.append(format_obb_line(ids[label], corners, w, h))
            counts[label] = counts.get(label, 0) + 1
        updates.append((stem, part, lines, counts))
    for stem, part, lines, _ in updates:
        atomic_write_text(dataset / "labels" / part / f"{stem}.txt", "".join(f"{ln}\n" for ln in lines))
    entry = {"source": str(xml_path.resolve()), "format": "cvat-images-1.1",
             "time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "images": len(updates),
             "boxes": sum(len(u[2]) for u in updates)}
    mpath = dataset / "manifest.json"
    try:
        manifest = json.loads(mpath.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        manifest = {"scenes": {}}
    for stem, part, _, counts in updates:
        rec = manifest.setdefault("scenes", {}).setdefault(stem, {"part": part})
        rec["counts"] = {n: counts.get(n, 0) for n in names} if kind == "obb" else counts
        rec["corrected"] = True
    manifest.setdefault("corrections", []).append(entry)
    atomic_write_json(mpath, manifest)
    return entry
