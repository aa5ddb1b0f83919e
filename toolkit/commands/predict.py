"""``grasptk predict MODEL --images DIR|FILE --out preds.json [--conf 0.25]``.

MODEL is a ``.pt`` (Ultralytics) or an export bundle (folder or its ``model.onnx``; needs only
onnxruntime). The output JSON holds, per image, the detections as toolkit types::

    {"model": ..., "task": "obb", "names": [...], "conf": 0.25,
     "images": [{"image": "pcd0100", "path": ..., "width": 640, "height": 480,
                 "boxes": [OrientedBox.to_dict(), ...],       # best first
                 "grasps": [Grasp2D.to_dict(), ...]}],        # grasp models only
     "skipped": [{"path": ..., "reason": ...}]}

Unreadable images are skipped and listed; the exit code is 0 unless no image could be read.
Options can also come from ``--config FILE`` (keys model, images, out, conf, imgsz) and ``--set``.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from toolkit.config import add_config_args, num, resolve
from toolkit.errors import UserError
from toolkit.io import atomic_write_json

HELP = "run a .pt model or an ONNX bundle on images; writes detections as toolkit types (JSON)"

IMG_SUFFIXES = (".bmp", ".jpeg", ".jpg", ".png", ".tif", ".tiff", ".webp")


@dataclass(frozen=True)
class PredictOptions:
    model: str = ""
    images: str = ""
    out: str = ""
    conf: float = num(0.25, 0.0, 1.0)
    imgsz: int | None = num(None, 32, 8192)


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("model", nargs="?", metavar="MODEL", help=".pt, export bundle folder, or model.onnx")
    parser.add_argument("--images", help="an image file or a folder of images (searched recursively)")
    parser.add_argument("--out", help="output JSON file")
    parser.add_argument("--conf", type=float, help="confidence threshold (default 0.25)")
    parser.add_argument("--imgsz", type=int, help=".pt only: input size (default: training imgsz)")
    add_config_args(parser)


def options_from_args(args: argparse.Namespace) -> PredictOptions:
    opts = resolve(PredictOptions, args, {k: getattr(args, k, None) for k in ("model", "images", "out", "conf", "imgsz")})
    for key in ("model", "images", "out"):
        if not getattr(opts, key):
            raise UserError(f"{'MODEL' if key == 'model' else '--' + key} is required")
    if not 0.0 <= opts.conf <= 1.0:
        raise UserError(f"--conf must be in [0, 1], got {opts.conf}")
    return opts


def list_images(source: str | Path) -> list[Path]:
    """Image files under a folder (sorted, recursive) or the one file given."""
    p = Path(source)
    if p.is_file():
        return [p]
    if p.is_dir():
        files = sorted(q for q in p.rglob("*") if q.suffix.lower() in IMG_SUFFIXES)
        if not files:
            raise UserError(f"{p}: no images ({', '.join(IMG_SUFFIXES)})")
        return files
    raise UserError(f"{p}: no such file or folder")


def _depth_beside(image: Path) -> Path | None:
    """The Cornell depth file of an RGB image (``pcd0100r.png`` -> ``pcd0100d.tiff``), if present."""
    stem = image.stem
    if not stem.endswith("r"):
        return None
    d = image.with_name(f"{stem[:-1]}d.tiff")
    return d if d.is_file() else None


def predict_images(model, images: list[Path], conf: float) -> tuple[list[dict], list[dict]]:
    """Run a loaded predictor over image files.

    Returns:
        ``(records, skipped)`` as in the module docstring.
    """
    import cv2

    records, skipped = [], []
    for path in images:
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if bgr is None:
            skipped.append({"path": str(path), "reason": "image does not decode"})
            continue
        rgb = bgr[..., ::-1]
        if getattr(model, "input_kind", "rgb") != "rgb":  # a depth / RGB-D grasp network
            depth_path = _depth_beside(path)
            if depth_path is None:
                skipped.append({"path": str(path), "reason": "the model needs depth: no Cornell d.tiff beside "
                                "the image (pcdXXXXr.png -> pcdXXXXd.tiff)"})
                continue
            from toolkit.cornell.reader import read_depth

            boxes = model.predict(np.ascontiguousarray(rgb), depth=read_depth(depth_path), conf=conf)
        else:
            boxes = model.predict(rgb, conf=conf)
        rec = {"image": path.stem, "path": str(path), "width": int(bgr.shape[1]), "height": int(bgr.shape[0]),
               "boxes": [b.to_dict() for b in boxes]}
        if model.task == "grasp":
            from toolkit.models import boxes_to_grasps

            rec["grasps"] = [g.to_dict() for g in boxes_to_grasps(model.task, boxes)]
        records.append(rec)
    return records, skipped


def run(args: argparse.Namespace) -> int:
    from toolkit.models import load

    opts = options_from_args(args)
    images = list_images(opts.images)
    model = load(opts.model, imgsz=opts.imgsz)
    records, skipped = predict_images(model, images, opts.conf)
    if not records:
        raise UserError(f"{opts.images}: no image could be read")
    atomic_write_json(opts.out, {"model": str(opts.model), "task": model.task, "names": list(model.names),
                                 "conf": opts.conf, "images": records, "skipped": skipped})
    n = sum(len(r["boxes"]) for r in records)
    print(f"{len(records)} image(s), {n} detection(s), {len(skipped)} skipped -> {opts.out}")
    return 0
