"""A tiny synthetic YOLO dataset builder for the training/export/model tests.

Images are small (64-160 px) flat-colour canvases with filled, rotated rectangles; labels are
written in the Ultralytics layout (``images/{train,val}``, ``labels/{train,val}``, ``data.yaml``
with an absolute ``path``). Everything is seeded, so the same call writes the same files.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import cv2
import numpy as np
import yaml

from toolkit.geometry import rect_to_corners

__all__ = ["make_yolo_dataset", "draw_scene", "tiny_config", "tiny_run", "run_cli_without_torch"]

_COLOURS_BGR = [(40, 40, 220), (40, 200, 40), (220, 120, 30), (200, 40, 200)]


def draw_scene(rng: np.random.Generator, size_wh: tuple[int, int], n_classes: int,
               n_boxes: int = 2) -> tuple[np.ndarray, list[tuple[int, np.ndarray]]]:
    """One image with ``n_boxes`` filled rotated rectangles.

    Args:
        rng: seeded generator.
        size_wh: image ``(width, height)`` in pixels.
        n_classes: classes to draw from (class ``k`` gets colour ``k``).
        n_boxes: rectangles per image.

    Returns:
        ``(image_bgr (H, W, 3) uint8, [(class_id, corners_px (4, 2)), ...])``; every corner lies
        inside the image.
    """
    w, h = size_wh
    img = np.full((h, w, 3), 200, np.uint8)
    img[:] = (rng.integers(150, 230), rng.integers(150, 230), rng.integers(150, 230))
    boxes: list[tuple[int, np.ndarray]] = []
    tries = 0
    while len(boxes) < n_boxes and tries < 200:
        tries += 1
        cls = int(rng.integers(n_classes))
        bw = rng.uniform(0.25, 0.45) * min(w, h)
        bh = bw * rng.uniform(0.35, 0.6)
        angle = rng.uniform(-np.pi / 2, np.pi / 2)
        cx, cy = rng.uniform(0.25 * w, 0.75 * w), rng.uniform(0.25 * h, 0.75 * h)
        corners = rect_to_corners(cx, cy, angle, bw, bh)
        if corners.min() < 1 or np.any(corners[:, 0] > w - 2) or np.any(corners[:, 1] > h - 2):
            continue
        cv2.fillPoly(img, [np.round(corners).astype(np.int32)], _COLOURS_BGR[cls % len(_COLOURS_BGR)])
        boxes.append((cls, corners))
    return img, boxes


def _label_line(task: str, cls: int, corners: np.ndarray, size_wh: tuple[int, int]) -> str:
    w, h = size_wh
    norm = corners / np.array([w, h], dtype=np.float64)
    if task == "obb":
        return f"{cls} " + " ".join(f"{v:.6f}" for v in norm.reshape(-1))
    x0, y0 = norm.min(axis=0)
    x1, y1 = norm.max(axis=0)
    return f"{cls} {(x0 + x1) / 2:.6f} {(y0 + y1) / 2:.6f} {x1 - x0:.6f} {y1 - y0:.6f}"


def make_yolo_dataset(root: str | Path, task: str = "obb", names: list[str] | None = None,
                      n_train: int = 6, n_val: int = 3, size_wh: tuple[int, int] = (128, 96),
                      seed: int = 0, n_boxes: int = 2) -> Path:
    """Write a tiny YOLO dataset and return the path of its ``data.yaml``.

    Args:
        root: dataset folder (created).
        task: ``"obb"`` (9-field lines) or ``"detect"`` (5-field lines).
        names: class names (default ``["a", "b"]``).
        n_train, n_val: images per split.
        size_wh: image size in pixels.
        seed: RNG seed.
        n_boxes: rectangles per image.
    """
    root = Path(root)
    names = list(names or ["a", "b"])
    rng = np.random.default_rng(seed)
    for split, n in (("train", n_train), ("val", n_val)):
        (root / "images" / split).mkdir(parents=True, exist_ok=True)
        (root / "labels" / split).mkdir(parents=True, exist_ok=True)
        for i in range(n):
            img, boxes = draw_scene(rng, size_wh, len(names), n_boxes)
            stem = f"{split}_{i:03d}"
            cv2.imwrite(str(root / "images" / split / f"{stem}.png"), img)
            lines = [_label_line(task, c, k, size_wh) for c, k in boxes]
            (root / "labels" / split / f"{stem}.txt").write_text("\n".join(lines) + "\n")
    data = {"path": str(root.resolve()), "train": "images/train", "val": "images/val",
            "names": dict(enumerate(names))}
    (root / "data.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
    return root / "data.yaml"


# --------------------------------------------------------------------------------------------
# one tiny trained model shared by the test files of a session

_TINY_CACHE: dict[str, Path] = {}

TINY_IMGSZ = 64


def tiny_config(data_yaml: Path, project: Path, name: str, task: str = "obb", epochs: int = 1,
                **extra) -> dict:
    """A training config for the tiny sets: small image size, no mosaic, one worker-less loader."""
    cfg = {"task": task, "data": str(data_yaml), "project": str(project), "name": name, "epochs": epochs,
           "imgsz": TINY_IMGSZ, "batch": 4, "workers": 0, "device": "cpu", "seed": 0,
           "augment": {"mosaic": 0.0}}
    cfg.update(extra)
    return cfg


def tiny_run(tmp_path_factory) -> Path:
    """Train a 3-epoch OBB model on a tiny set once per session and export it; returns the run dir.

    The run dir holds ``weights/best.pt`` and ``export/`` (``model.onnx`` + ``model.json``);
    its dataset is ``<run>/../ds`` (images under ``ds/images/val``).
    """
    if "run" not in _TINY_CACHE:
        from toolkit.export import export_run
        from toolkit.train import train

        root = tmp_path_factory.mktemp("tiny_model")
        data = make_yolo_dataset(root / "ds", "obb", n_train=6, n_val=3, size_wh=(96, 80), seed=11)
        result = train(tiny_config(data, root / "training", "tiny", epochs=3, batch=2, nbs=2,
                                   optimizer="SGD", lr0=0.01, warmup_epochs=0))
        export_run(result.run_dir)
        _TINY_CACHE["run"] = result.run_dir
    return _TINY_CACHE["run"]


# --------------------------------------------------------------------------------------------
# running the CLI where torch and ultralytics cannot be imported

_BLOCKED_CLI = textwrap.dedent("""
    import sys

    class Block:
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in ("torch", "torchvision", "ultralytics"):
                raise ImportError(f"blocked: {name}")
            return None

    sys.meta_path.insert(0, Block())
    from toolkit.cli import main

    rc = main(sys.argv[1:])
    leaked = [m for m in ("torch", "ultralytics") if m in sys.modules]
    assert not leaked, leaked
    sys.exit(rc)
""")


def run_cli_without_torch(argv: list[str], cwd: Path) -> subprocess.CompletedProcess:
    """``grasptk ARGV`` in a fresh interpreter whose import system refuses torch and ultralytics."""
    repo = Path(__file__).resolve().parents[1]
    env = dict(os.environ, PYTHONPATH=str(repo))
    return subprocess.run([sys.executable, "-c", _BLOCKED_CLI, *argv], capture_output=True, text=True,
                          env=env, timeout=120, cwd=cwd)
