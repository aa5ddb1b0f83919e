"""``grasptk bench predict``: detector latency per 640x480 image, ``.pt`` (Ultralytics/PyTorch) vs
the ONNX bundle (onnxruntime + numpy post-processing), on this machine's CPU.

The model is YOLO11n-OBB built from its YAML, untrained (latency does not depend on the weights;
no training or download needed), saved as a ``.pt`` and exported with :func:`toolkit.export.export_run`
into a temporary folder. Each backend is warmed up, then timed per call of ``predict`` (letterbox,
network, decoding, NMS, mapping back) on the same synthetic 640x480 scene. ``--quick`` uses a
320 px input and 5 repetitions (a smoke test, not the figure).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from toolkit.benchmarks import time_calls_ms

HELP = "detector latency per 640x480 image: .pt (Ultralytics) vs ONNX bundle (onnxruntime), median and p95"

#: per-image latency the robot-side bundle should meet on a 2-core CPU (a 5 Hz perception loop)
TARGET_ONNX_MS = 200.0


def synthetic_scene(seed: int = 0, size_wh: tuple[int, int] = (640, 480)) -> np.ndarray:
    """A ``(480, 640, 3)`` uint8 RGB image: grey table, a few filled rotated rectangles."""
    import cv2

    from toolkit.geometry import rect_to_corners

    rng = np.random.default_rng(seed)
    w, h = size_wh
    img = np.full((h, w, 3), 170, np.uint8)
    for _ in range(5):
        c = rect_to_corners(rng.uniform(100, w - 100), rng.uniform(100, h - 100), rng.uniform(-1.5, 1.5),
                            rng.uniform(40, 160), rng.uniform(20, 60))
        cv2.fillPoly(img, [np.round(c).astype(np.int32)], tuple(int(v) for v in rng.integers(0, 255, 3)))
    return img


def build_untrained_run(root: Path, model_yaml: str = "yolo11n-obb.yaml") -> Path:
    """``root/weights/best.pt`` from an Ultralytics model YAML (random weights); returns ``root``."""
    from toolkit.models.ultralytics_adapter import import_ultralytics

    import_ultralytics()
    from ultralytics import YOLO

    (root / "weights").mkdir(parents=True, exist_ok=True)
    YOLO(model_yaml).save(str(root / "weights" / "best.pt"))
    return root


def run(args) -> list[dict]:
    from toolkit.export import export_run
    from toolkit.models import load

    quick = bool(getattr(args, "quick", False))
    repeat = getattr(args, "repeat", None) or (5 if quick else 30)
    imgsz = 320 if quick else 640
    image = synthetic_scene()
    rows = []
    with tempfile.TemporaryDirectory(prefix="grasptk-bench-") as tmp:
        run_dir = build_untrained_run(Path(tmp) / "run")
        export_run(run_dir, imgsz=imgsz)
        backends = {"pt": load(run_dir / "weights" / "best.pt", imgsz=imgsz), "onnx": load(run_dir / "export")}
        for name, model in backends.items():
            times = time_calls_ms(lambda m=model: m.predict(image, conf=0.25), repeat, warmup=3)
            target = TARGET_ONNX_MS if name == "onnx" else None
            median = float(np.median(times))
            rows.append({
                "name": f"predict_{name}",
                "backend": "ultralytics/pytorch" if name == "pt" else "onnxruntime+numpy",
                "model": "yolo11n-obb (untrained)",
                "image": "640x480",
                "imgsz": imgsz,
                "n": int(repeat),
                "median_ms": median,
                "p95_ms": float(np.percentile(times, 95)),
                "threads": os.cpu_count(),
                "target": f"median <= {TARGET_ONNX_MS:.0f} ms" if target else "report only",
                "ok": (median <= target) if target else True,
            })
    return rows
