"""The one door to Ultralytics: offline set-up, ``.pt`` prediction, results -> toolkit types.

Every module that needs Ultralytics calls :func:`import_ultralytics` instead of importing it, so
the offline hygiene lives in one place:

* ``YOLO_OFFLINE=1`` and ``YOLO_AUTOINSTALL=false`` are set before the first import (no hub
  events, no pip installs, no update checks).
* ``check_font`` is replaced by a local resolver: Ultralytics 8.4.190 calls it on every dataset
  check and in its plotting ``Annotator``, and when ``Arial.ttf`` is not in its config folder it
  probes ``https://github.com/...`` with ``requests.head`` (``YOLO_OFFLINE`` does not gate this).
  The replacement returns a font that ships with matplotlib (DejaVu Sans), so plotting works and
  nothing touches the network.

Models are built from Ultralytics YAMLs (``yolo11n-obb.yaml``) unless a local ``.pt`` is given:
:func:`check_local_model` refuses a ``.pt`` name that does not exist locally, since Ultralytics
would try to download it.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from toolkit.errors import UserError
from toolkit.geometry import OrientedBox

__all__ = [
    "import_ultralytics",
    "local_font_path",
    "check_local_model",
    "results_to_boxes",
    "UltralyticsPredictor",
    "ULTRALYTICS_ANGLE_CONVENTION",
]

#: How Ultralytics 8.4 reports OBB angles (``obb.xywhr``): radians, box ``w`` along the angle.
ULTRALYTICS_ANGLE_CONVENTION = (
    "xywhr: centre (x, y) px, w along angle r, h across it; r in radians, pixel frame "
    "(x right, y down, positive = clockwise on screen); the head predicts r in [-pi/4, 3pi/4)"
)

_PATCHED = False


def local_font_path() -> str:
    """A TrueType font shipped with matplotlib (no download), for Ultralytics' annotator."""
    from matplotlib import font_manager

    return font_manager.findfont("DejaVu Sans", fallback_to_default=True)


def _offline_check_font(font: str = "Arial.ttf"):
    """Drop-in for ``ultralytics.utils.checks.check_font`` that never downloads."""
    from ultralytics.utils import USER_CONFIG_DIR

    local = USER_CONFIG_DIR / Path(font).name
    return local if local.exists() else Path(local_font_path())


def import_ultralytics():
    """Import Ultralytics offline (see module docstring) and return the package.

    Returns:
        The ``ultralytics`` module.
    """
    global _PATCHED
    os.environ["YOLO_OFFLINE"] = "1"
    os.environ["YOLO_AUTOINSTALL"] = "false"
    import ultralytics

    if not _PATCHED:
        import ultralytics.data.utils as data_utils
        import ultralytics.utils.checks as checks
        import ultralytics.utils.plotting as plotting

        for module in (checks, data_utils, plotting):
            module.check_font = _offline_check_font
        _PATCHED = True
    return ultralytics


def check_local_model(model: str | os.PathLike) -> str:
    """Validate a model spec: an Ultralytics YAML name/path, or an existing local ``.pt``.

    Raises:
        UserError: a ``.pt`` that does not exist here (Ultralytics would try to download it),
            or another suffix.
    """
    spec = str(model)
    suffix = Path(spec).suffix.lower()
    if suffix in (".yaml", ".yml"):
        return spec
    if suffix == ".pt":
        if not Path(spec).is_file():
            raise UserError(f"{spec}: model weights not found (weights are never downloaded; "
                            "give a local .pt or a model YAML such as yolo11n-obb.yaml)")
        return spec
    raise UserError(f"{spec}: model must be a local .pt or an Ultralytics model YAML")


def _numpy(t) -> np.ndarray:
    return t.cpu().numpy() if hasattr(t, "cpu") else np.asarray(t)


def results_to_boxes(result, names: list[str]) -> list[OrientedBox]:
    """One Ultralytics ``Results`` -> OrientedBoxes in original-image pixels, best score first.

    OBB results are read from ``obb.xywhr`` (angle in radians, ``w`` along it); detect results
    from ``boxes.xywh`` with angle 0.

    Args:
        result: an ``ultralytics.engine.results.Results``.
        names: class names by id.
    """
    if getattr(result, "obb", None) is not None:
        xywhr = _numpy(result.obb.xywhr).reshape(-1, 5)
        conf, cls = _numpy(result.obb.conf).reshape(-1), _numpy(result.obb.cls).reshape(-1)
    elif getattr(result, "boxes", None) is not None:
        xywh = _numpy(result.boxes.xywh).reshape(-1, 4)
        xywhr = np.column_stack([xywh, np.zeros(len(xywh))])
        conf, cls = _numpy(result.boxes.conf).reshape(-1), _numpy(result.boxes.cls).reshape(-1)
    else:
        return []
    order = np.argsort(-conf, kind="stable")
    out = []
    for i in order:
        cx, cy, w, h, r = (float(v) for v in xywhr[i])
        cid = int(cls[i])
        out.append(OrientedBox(cx, cy, w, h, r, cid, float(conf[i]), names[cid] if cid < len(names) else str(cid)))
    return out


def _run_validated_conf(weights: Path) -> float | None:
    """``conf_f1`` of the training run holding ``weights`` (``RUN/weights/x.pt`` -> ``RUN/metrics.json``),
    or None: not a run folder, no metrics, or no useful threshold recorded."""
    import json

    from toolkit.models import checked_conf

    metrics = weights.parent.parent / "metrics.json"
    if weights.parent.name != "weights" or not metrics.is_file():
        return None
    try:
        return checked_conf(json.loads(metrics.read_text(encoding="utf-8")).get("conf_f1"))
    except (OSError, ValueError, AttributeError):
        return None


class UltralyticsPredictor:
    """A ``.pt`` model behind the toolkit's predictor interface.

    Prediction uses a fixed square letterbox of ``imgsz`` (``rect=False``), the same
    preprocessing as the ONNX bundle, so the two give the same detections.

    Attributes:
        task: ``"obb"``, ``"detect"`` or ``"grasp"`` (an OBB model whose classes are the grasp
            classes of :mod:`toolkit.labels.grasps`).
        names: class names by id.
        imgsz: network input size in pixels (square).
        validated_conf: the confidence where the run's validation F1 peaked (``conf_f1`` of the
            ``metrics.json`` of the run folder holding ``weights/<name>.pt``), or None.
    """

    def __init__(self, path: str | os.PathLike, imgsz: int | None = None, device: str | None = None,
                 iou: float = 0.7) -> None:
        path = Path(path)
        if not path.is_file():
            raise UserError(f"{path}: model file not found")
        import_ultralytics()
        from ultralytics import YOLO

        from toolkit.models import infer_task

        self.path = path
        self.model = YOLO(str(path))
        self.names = [self.model.names[i] for i in sorted(self.model.names)]
        self.ultralytics_task = self.model.task
        self.task = infer_task(self.model.task, self.names)
        self.imgsz = int(imgsz or self.model.overrides.get("imgsz") or 640)
        self.device = device or "cpu"
        self.iou = iou
        self.validated_conf = _run_validated_conf(path)

    def predict(self, image_rgb: np.ndarray, conf: float = 0.25) -> list[OrientedBox]:
        """Detections in one image.

        Args:
            image_rgb: ``(H, W, 3)`` uint8, RGB.
            conf: confidence threshold.

        Returns:
            OrientedBoxes in original-image pixels, best first.
        """
        bgr = np.ascontiguousarray(np.asarray(image_rgb)[..., ::-1])
        results = self.model.predict(bgr, conf=conf, iou=self.iou, imgsz=self.imgsz, rect=False,
                                     device=self.device, verbose=False, save=False)
        return results_to_boxes(results[0], self.names)

    def predict_grasps(self, image_rgb: np.ndarray, conf: float = 0.25, depth=None, center_xy=None):
        """Grasp2D list (grasp task only), best first; see :func:`toolkit.models.boxes_to_grasps`.
        ``depth`` and ``center_xy`` are accepted for interface parity with the grasp network and
        ignored (these models see the whole RGB image)."""
        from toolkit.models import boxes_to_grasps

        return boxes_to_grasps(self.task, self.predict(image_rgb, conf))
