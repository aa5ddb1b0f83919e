"""Training runs: a YAML config -> a validated dataset -> an Ultralytics run in ``training/<run>/``.

Config keys (a YAML mapping; ``--set key=value`` overrides single values):

* ``task``: ``obb`` (edge/corner features, grasp rectangles) or ``detect`` (household objects).
* ``data``: the dataset's ``data.yaml`` (relative paths resolve against the working directory).
* ``model``: an Ultralytics model YAML (``yolo11n-obb.yaml``, trained from scratch; the default
  for the task) or a local ``.pt`` to fine-tune. Nothing is ever downloaded.
* ``init``: start from another run's weights: a run folder (its ``weights/best.pt``, else
  ``last.pt``) or a ``.pt`` file. The weights are loaded into ``model``'s architecture layer by
  layer where shapes match (so a model pre-trained on synthetic scenes can be fine-tuned on real
  ones, even with another class list); the resolved path and its sha256 are saved in the run's
  ``config.yaml`` (``init``, ``init_sha256``) and so reach the export bundle's ``model.json``.
* ``name`` / ``project``: the run folder ``<project>/<name>`` (default ``training/<config stem>``;
  an existing folder gets a ``-2``, ``-3`` ... suffix unless resuming).
* ``device``: ``auto`` (CUDA device 0 when available, else ``cpu``), or any Ultralytics device.
* ``augment``: Ultralytics' own augmentation arguments (``degrees``, ``fliplr``, ``mosaic`` ...)
  plus ``albumentations``: a list of ``{name: TransformName, <param>: value, ...}`` built into
  Albumentations transforms and passed as Ultralytics' ``augmentations`` train argument (they
  replace Ultralytics' default Albumentations set and run on training batches only).
* ``cornell``: ``{enabled: auto|true|false, conf: 0.001}``: the Cornell metric on the validation
  images after training (``auto``: for grasp models, i.e. classes ``grasp, grasp_short``).
* Any other key must be an Ultralytics train argument under its Ultralytics name (``epochs``,
  ``imgsz``, ``batch``, ``seed``, ``workers``, ``patience``, ``lr0``, ``time`` ...).

Defaults are small-CPU friendly: ``amp=False`` (the AMP check would download a model),
``plots=False`` (the toolkit writes its own ``curves.png``), ``workers=0``, ``deterministic``.

The run folder holds ``weights/{best,last}.pt`` (Ultralytics), ``config.yaml`` (the resolved
config), ``data.yaml`` (the dataset descriptor with an absolute ``path``, what was trained on),
``results.csv`` (Ultralytics), ``metrics.json`` (overall and per-class mAP50 / mAP50-95 on the
validation split, ``conf_f1`` and ``f1``: the confidence where the validation F1 peaks and that
F1, :func:`f1_optimal_conf`, and the Cornell metric for grasp models) and ``curves.png``.
"""

from __future__ import annotations

import copy
import csv
import difflib
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from toolkit import __version__
from toolkit.errors import UserError
from toolkit.io import atomic_write_bytes, atomic_write_json, atomic_write_text

__all__ = [
    "DEFAULTS",
    "TASK_MODELS",
    "AUGMENT_KEYS",
    "resolve_config",
    "build_albumentations",
    "DatasetInfo",
    "validate_dataset",
    "init_weights",
    "resolve_init",
    "train",
    "TrainResult",
    "detection_metrics",
    "cornell_validation",
    "write_curves",
]

TASK_MODELS = {"obb": "yolo11n-obb.yaml", "detect": "yolo11n.yaml"}

DEFAULTS: dict = {
    "task": "obb",
    "data": None,
    "model": None,
    "init": None,
    "name": None,
    "project": "training",
    "epochs": 10,
    "imgsz": 320,
    "batch": 8,
    "device": "auto",
    "seed": 0,
    "workers": 0,
    "patience": 50,
    "deterministic": True,
    "amp": False,
    "plots": False,
    "augment": {},
    "cornell": {"enabled": "auto", "conf": 0.001},
}

#: Ultralytics augmentation arguments accepted under ``augment:``.
AUGMENT_KEYS = ("hsv_h", "hsv_s", "hsv_v", "degrees", "translate", "scale", "shear", "perspective",
                "flipud", "fliplr", "bgr", "mosaic", "mixup", "cutmix", "copy_paste", "copy_paste_mode",
                "auto_augment", "erasing", "close_mosaic")

_TOOLKIT_KEYS = ("task", "data", "model", "init", "name", "project", "augment", "cornell")
#: Ultralytics arguments the toolkit sets itself or that make no sense in a training config.
_RESERVED = ("mode", "resume", "exist_ok", "augmentations", "source", "format", "cfg", "tracker", "save_dir")

IMG_SUFFIXES = (".bmp", ".jpeg", ".jpg", ".png", ".tif", ".tiff", ".webp", ".dng", ".mpo", ".pfm", ".heic")


# --------------------------------------------------------------------------------------------
# config


def _ultralytics_arg_names() -> set[str]:
    from toolkit.models.ultralytics_adapter import import_ultralytics

    import_ultralytics()
    from ultralytics.cfg import DEFAULT_CFG_DICT

    return set(DEFAULT_CFG_DICT)


def _unknown(key: str, valid, where: str) -> UserError:
    close = difflib.get_close_matches(key, sorted(valid), n=3)
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    return UserError(f"{where}: unknown key {key!r}{hint}")


def _merge(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else copy.deepcopy(v)
    return out


def resolve_config(raw: dict, where: str = "config", default_name: str = "run") -> dict:
    """Validate a training config and fill in defaults (pure apart from reading Ultralytics' key list).

    Args:
        raw: the YAML mapping after ``--set`` overrides.
        where: the config's name for error messages.
        default_name: run name when the config has none (the config file's stem).

    Returns:
        The resolved config (a new dict): every default present, ``model`` and ``device``
        resolved, ``data`` an absolute path string.

    Raises:
        UserError: unknown keys (with a suggestion), bad task, bad types, missing ``data``.
    """
    if not isinstance(raw, dict):
        raise UserError(f"{where}: a training config must be a mapping")
    ul_keys = _ultralytics_arg_names()
    valid_top = (set(ul_keys) - set(_RESERVED)) | set(_TOOLKIT_KEYS)
    for key in raw:
        if key not in valid_top:
            raise _unknown(key, valid_top, where)
    cfg = _merge(DEFAULTS, raw)
    if cfg["task"] not in TASK_MODELS:
        raise UserError(f"{where}: task must be one of {', '.join(TASK_MODELS)}, got {cfg['task']!r}")
    if not cfg.get("data"):
        raise UserError(f"{where}: 'data' (the dataset's data.yaml) is required")
    cfg["data"] = str(Path(cfg["data"]).expanduser().resolve())
    cfg["model"] = str(cfg["model"] or TASK_MODELS[cfg["task"]])
    if cfg.get("init"):
        cfg["init"] = str(init_weights(cfg["init"], where))
    cfg["name"] = str(cfg["name"] or default_name)
    cfg["project"] = str(cfg["project"] or "training")
    cfg["device"] = _resolve_device(cfg["device"])
    augment = cfg.get("augment") or {}
    if not isinstance(augment, dict):
        raise UserError(f"{where}: 'augment' must be a mapping")
    for key in augment:
        if key not in (*AUGMENT_KEYS, "albumentations"):
            raise _unknown(key, (*AUGMENT_KEYS, "albumentations"), f"{where}: augment")
        if key in raw and key != "albumentations":
            raise UserError(f"{where}: {key!r} is given both at the top level and under augment")
    build_albumentations(augment.get("albumentations") or [], f"{where}: augment.albumentations")
    cornell = cfg.get("cornell") or {}
    if not isinstance(cornell, dict) or set(cornell) - {"enabled", "conf"}:
        raise UserError(f"{where}: 'cornell' takes only enabled (auto|true|false) and conf")
    if cornell.get("enabled", "auto") not in ("auto", True, False):
        raise UserError(f"{where}: cornell.enabled must be auto, true or false")
    for key in ("epochs", "imgsz", "batch", "workers"):
        if isinstance(cfg.get(key), bool) or not isinstance(cfg.get(key), int):
            raise UserError(f"{where}: {key} must be an integer, got {cfg.get(key)!r}")
    return cfg


def init_weights(source, where: str = "init") -> Path:
    """The ``.pt`` an ``init`` names: a run folder's ``weights/best.pt`` (else ``last.pt``), or a file.

    Raises:
        UserError: nothing there, or not a ``.pt``.
    """
    p = Path(str(source)).expanduser()
    if p.is_dir():
        for name in ("best.pt", "last.pt"):
            if (p / "weights" / name).is_file():
                return (p / "weights" / name).resolve()
        raise UserError(f"{where}: {p} is not a training run folder (no weights/best.pt or last.pt)")
    if not p.is_file():
        raise UserError(f"{where}: init weights not found: {p}")
    if p.suffix != ".pt":
        raise UserError(f"{where}: init must be a run folder or a .pt file, got {p.name}")
    return p.resolve()


def resolve_init(source, where: str = "init") -> tuple[Path, str]:
    """``(weights path, its sha256)`` of an ``init`` (:func:`init_weights`); what a run records.

    The one resolution of ``init`` for every trainer (Ultralytics runs and the grasp network).
    """
    path = init_weights(source, where)
    return path, _sha256(path)


def _sha256(path: Path) -> str:
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _resolve_device(device) -> str:
    """``auto`` -> ``"0"`` when CUDA is available, else ``"cpu"``; anything else as given."""
    if str(device).lower() != "auto":
        return str(device)
    import torch

    return "0" if torch.cuda.is_available() else "cpu"


def build_albumentations(specs: list, where: str = "albumentations") -> list:
    """Albumentations transforms from ``[{name: Blur, p: 0.1, blur_limit: [3, 5]}, ...]``.

    Lists become tuples (Albumentations' range parameters). Compose-type transforms are not
    accepted (write the steps flat).

    Raises:
        UserError: not a list of mappings, unknown transform name, or bad parameters.
    """
    if not specs:
        return []
    if not isinstance(specs, list):
        raise UserError(f"{where}: expected a list of {{name: Transform, ...params}}")
    os.environ.setdefault("NO_ALBUMENTATIONS_UPDATE", "1")
    import albumentations as A

    out = []
    for i, spec in enumerate(specs):
        if not isinstance(spec, dict) or "name" not in spec:
            raise UserError(f"{where}[{i}]: expected a mapping with 'name'")
        name = str(spec["name"])
        cls = getattr(A, name, None)
        if not (isinstance(cls, type) and issubclass(cls, A.BasicTransform)):
            known = [n for n in dir(A) if isinstance(getattr(A, n), type) and issubclass(getattr(A, n), A.BasicTransform)]
            raise _unknown(name, known, f"{where}[{i}] (Albumentations transform)")
        params = {k: tuple(v) if isinstance(v, list) else v for k, v in spec.items() if k != "name"}
        try:
            out.append(cls(**params))
        except Exception as exc:  # pydantic validation errors, TypeError for unknown params
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise UserError(f"{where}[{i}] {name}: bad parameters ({first})") from None
    return out


# --------------------------------------------------------------------------------------------
# dataset validation


@dataclass(frozen=True)
class DatasetInfo:
    """A validated dataset.

    Attributes:
        data_yaml: the descriptor.
        root: its resolved ``path``.
        names: class names by id.
        images: split -> image paths (``train``, ``val``, optionally ``test``).
        n_labels: split -> number of label lines.
        n_background: split -> images without a label file or with an empty one.
    """

    data_yaml: Path
    root: Path
    names: list[str]
    images: dict[str, list[Path]] = field(repr=False)
    n_labels: dict[str, int]
    n_background: dict[str, int]

    def summary(self) -> dict:
        return {"data_yaml": str(self.data_yaml), "root": str(self.root), "names": self.names,
                "images": {k: len(v) for k, v in self.images.items()}, "labels": dict(self.n_labels),
                "background_images": dict(self.n_background)}


def label_path(image_path: Path) -> Path:
    """Ultralytics' rule: the last ``/images/`` in the path becomes ``/labels/``, suffix ``.txt``."""
    parts = list(image_path.parts)
    for i in range(len(parts) - 2, -1, -1):
        if parts[i] == "images":
            parts[i] = "labels"
            return Path(*parts).with_suffix(".txt")
    return image_path.with_suffix(".txt")


def _names(data: dict, where: str) -> list[str]:
    names = data.get("names")
    if isinstance(names, dict):
        try:
            keys = sorted(int(k) for k in names)
        except (TypeError, ValueError):
            raise UserError(f"{where}: 'names' keys must be class ids 0..N-1") from None
        if keys != list(range(len(keys))):
            raise UserError(f"{where}: 'names' ids must be 0..{len(keys) - 1}, got {keys}")
        return [str(names[k] if k in names else names[str(k)]) for k in keys]
    if isinstance(names, list) and names:
        return [str(n) for n in names]
    raise UserError(f"{where}: 'names' must be a non-empty list or an id -> name mapping")


def _split_images(root: Path, entry, where: str) -> list[Path]:
    entries = entry if isinstance(entry, list) else [entry]
    images: list[Path] = []
    for e in entries:
        p = Path(str(e))
        p = p if p.is_absolute() else root / p
        if p.is_dir():
            images += sorted(q for q in p.rglob("*") if q.suffix.lower() in IMG_SUFFIXES)
        elif p.is_file() and p.suffix == ".txt":
            for line in p.read_text(encoding="utf-8").splitlines():
                if line.strip():
                    q = Path(line.strip())
                    images.append(q if q.is_absolute() else (p.parent / q).resolve())
        else:
            raise UserError(f"{where}: {p} does not exist")
    return images


def _check_label_file(path: Path, task: str, nc: int) -> tuple[int, str | None]:
    """Number of lines and the first problem (``"path:line: reason"``) or None."""
    fields = 9 if task == "obb" else 5
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        return 0, f"{path}: not readable ({exc})"
    n = 0
    for i, line in enumerate(text.splitlines(), 1):
        parts = line.split()
        if not parts:
            continue
        n += 1
        if len(parts) != fields:
            return n, f"{path}:{i}: expected {fields} fields for {task} labels, got {len(parts)}"
        try:
            vals = [float(v) for v in parts]
        except ValueError:
            return n, f"{path}:{i}: non-numeric value"
        cls = vals[0]
        if not (cls.is_integer() and 0 <= cls < nc):
            return n, f"{path}:{i}: class id {parts[0]} out of range 0..{nc - 1}"
        coords = np.array(vals[1:])
        if not np.all(np.isfinite(coords)) or coords.min() < 0.0 or coords.max() > 1.0:
            return n, f"{path}:{i}: coordinates must be normalised to [0, 1]"
        if task == "detect" and (coords[2] <= 0 or coords[3] <= 0):
            return n, f"{path}:{i}: box width and height must be > 0"
    return n, None


def _check_image(path: Path) -> str | None:
    from PIL import Image

    try:
        with Image.open(path) as im:
            im.verify()
    except Exception as exc:  # PIL raises many types for broken files
        return f"{path}: image does not decode ({type(exc).__name__})"
    return None


def validate_dataset(data_yaml: str | os.PathLike, task: str, max_problems: int = 5) -> DatasetInfo:
    """Check a YOLO dataset before training; fail naming what is wrong.

    Checks: ``data.yaml`` exists and is a mapping with ``train``, ``val`` and ``names``; the
    split paths exist and hold images; label files exist for at least one image per split and
    parse (``9`` fields for OBB, ``5`` for detect; class ids in range; coordinates in
    ``[0, 1]``); every image decodes.

    Args:
        data_yaml: the descriptor.
        task: ``obb`` or ``detect``.
        max_problems: problems quoted in the error (all are counted).

    Raises:
        UserError: one line naming the first problems and how many there are.
    """
    path = Path(data_yaml)
    if not path.is_file():
        raise UserError(f"{path}: dataset descriptor not found (run `grasptk convert` first?)")
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        raise UserError(f"{path}: not valid YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(data, dict):
        raise UserError(f"{path}: must be a YAML mapping")
    for key in ("train", "val"):
        if not data.get(key):
            raise UserError(f"{path}: missing {key!r}")
    names = _names(data, str(path))
    root = Path(str(data.get("path") or path.parent)).expanduser()
    if not root.is_absolute():
        root = (path.parent / root) if (path.parent / root).is_dir() else root.resolve()
    root = root.resolve()
    if not root.is_dir():
        raise UserError(f"{path}: dataset folder {root} does not exist")
    images, n_labels, n_bg, problems = {}, {}, {}, []
    for split in ("train", "val", "test"):
        if not data.get(split):
            continue
        imgs = _split_images(root, data[split], f"{path}: {split}")
        if not imgs:
            raise UserError(f"{path}: split {split!r} has no images")
        n_lab = n_empty = n_files = 0
        for img in imgs:
            if (p := _check_image(img)) is not None:
                problems.append(p)
            lab = label_path(img)
            if not lab.is_file():
                n_empty += 1
                continue
            n_files += 1
            count, problem = _check_label_file(lab, task, len(names))
            n_lab += count
            n_empty += count == 0
            if problem:
                problems.append(problem)
        if n_files == 0:
            problems.append(f"{split}: no label files (expected e.g. {label_path(imgs[0])})")
        images[split], n_labels[split], n_bg[split] = imgs, n_lab, n_empty
    if problems:
        shown = "; ".join(problems[:max_problems])
        more = f" (and {len(problems) - max_problems} more)" if len(problems) > max_problems else ""
        raise UserError(f"{path}: dataset is not valid: {len(problems)} problem(s): {shown}{more}")
    return DatasetInfo(path.resolve(), root, names, images, n_labels, n_bg)


def resolved_data_yaml(info: DatasetInfo, original: dict) -> str:
    """The descriptor to train on: the original with an absolute ``path`` and list ``names``."""
    out = dict(original)
    out["path"] = str(info.root)
    out["names"] = dict(enumerate(info.names))
    return yaml.safe_dump(out, sort_keys=False)


# --------------------------------------------------------------------------------------------
# metrics


def _f(v) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def detection_metrics(metrics, names: list[str]) -> dict:
    """Ultralytics' validation metrics (``DetMetrics``/``OBBMetrics``) -> plain dict.

    Returns:
        ``{"map50", "map50_95", "precision", "recall", "per_class": {name: {...}}}``;
        classes without validation instances have ``None`` values.
    """
    box = metrics.box
    per_class = {n: {"map50": None, "map50_95": None, "precision": None, "recall": None, "present": False}
                 for n in names}
    for i, c in enumerate(np.asarray(box.ap_class_index).astype(int).tolist()):
        per_class[names[c]] = {"map50": _f(box.ap50[i]), "map50_95": _f(box.ap[i]), "precision": _f(box.p[i]),
                               "recall": _f(box.r[i]), "present": True}
    return {"map50": _f(box.map50), "map50_95": _f(box.map), "precision": _f(box.mp), "recall": _f(box.mr),
            **f1_optimal_conf(getattr(box, "px", None), getattr(box, "f1_curve", None)), "per_class": per_class}


#: below this validation F1 a model found nothing worth a threshold (``conf_f1`` is None)
MIN_USEFUL_F1 = 0.01


def f1_optimal_conf(px, f1_curve) -> dict:
    """The confidence threshold where the validation F1 peaks, Ultralytics' own rule (the
    class-mean F1 curve smoothed by a 0.1-wide box filter, its argmax); the precision and recall
    Ultralytics reports are taken at this confidence too.

    Args:
        px: ``(K,)`` confidences (Ultralytics: 1000 points on [0, 1]).
        f1_curve: ``(C, K)`` F1 per class present in the validation labels, at each confidence.

    Returns:
        ``{"conf_f1": float | None, "f1": float | None}``; ``conf_f1`` is None when there is no
        curve or its peak F1 is below :data:`MIN_USEFUL_F1` (no threshold makes the model useful).
    """
    if px is None or f1_curve is None:
        return {"conf_f1": None, "f1": None}
    px, f1 = np.asarray(px, float), np.asarray(f1_curve, float)
    if f1.ndim != 2 or f1.shape[0] == 0 or f1.shape[1] != px.size or px.size == 0:
        return {"conf_f1": None, "f1": None}
    from toolkit.models.ultralytics_adapter import import_ultralytics

    import_ultralytics()
    from ultralytics.utils.metrics import smooth

    mean = f1.mean(0)
    i = int(smooth(mean, 0.1).argmax())
    peak = _f(mean[i])
    if peak is None or peak < MIN_USEFUL_F1:
        return {"conf_f1": None, "f1": peak}
    return {"conf_f1": _f(px[i]), "f1": peak}


def _gt_grasp_corners(label_file: Path, img_w: int, img_h: int) -> np.ndarray:
    """``(N, 4, 2)`` Cornell-order corners of the grasp labels in one OBB label file."""
    from toolkit.labels.grasps import label_line_to_grasp

    lines = label_file.read_text(encoding="utf-8").splitlines() if label_file.is_file() else []
    out = [label_line_to_grasp(line, img_w, img_h).corners() for line in lines if line.strip()]
    return np.asarray(out, dtype=np.float64).reshape(-1, 4, 2)


def cornell_validation(weights: str | os.PathLike, images: list[Path], imgsz: int, conf: float = 0.001,
                       device: str = "cpu") -> dict:
    """The Cornell metric (top-1, exact IoU, full image) of a grasp model on labelled images.

    Ground truth comes from the images' OBB label files through ``obb_to_grasp``; predictions
    are the model's grasps ranked by score.

    Returns:
        :meth:`toolkit.metrics.MetricsResult.to_json` without the per-image detail, plus
        ``conf`` and ``source``.
    """
    import cv2

    from toolkit.metrics import MetricConfig, evaluate
    from toolkit.models.ultralytics_adapter import UltralyticsPredictor

    model = UltralyticsPredictor(weights, imgsz=imgsz, device=device)
    preds, gts = {}, {}
    for img_path in images:
        bgr = cv2.imread(str(img_path), cv2.IMREAD_COLOR)
        if bgr is None:
            continue
        key = str(img_path)
        gts[key] = _gt_grasp_corners(label_path(img_path), bgr.shape[1], bgr.shape[0])
        preds[key] = model.predict_grasps(bgr[..., ::-1], conf=conf)
    result = evaluate(preds, gts, MetricConfig()).to_json()
    result.pop("per_image_detail", None)
    result["per_image"] = {Path(k).stem: v for k, v in result["per_image"].items()}
    result["missing_predictions"] = [Path(k).stem for k in result["missing_predictions"]]
    result["no_ground_truth"] = [Path(k).stem for k in result["no_ground_truth"]]
    result.update({"conf": conf, "source": "toolkit.metrics.evaluate (top-1, exact IoU, full image)"})
    return result


def write_curves(results_csv: Path, out_png: Path) -> Path | None:
    """Plot every numeric column of Ultralytics' ``results.csv`` against the epoch."""
    if not results_csv.is_file():
        return None
    with results_csv.open(newline="") as fh:
        rows = [{k.strip(): v for k, v in r.items()} for r in csv.DictReader(fh)]
    if not rows:
        return None
    from toolkit.viz.plots import Panel, line_panels_png

    epochs = [float(r["epoch"]) for r in rows]
    cols = [k for k in rows[0] if k not in ("epoch", "time") and not k.startswith("lr/")]

    def value(v) -> float:
        try:
            return float(v)
        except (TypeError, ValueError):
            return float("nan")

    panels = [Panel({"": (epochs, [value(r[c]) for r in rows])}, c, "epoch", legend=False) for c in cols]
    return atomic_write_bytes(out_png, line_panels_png(panels, cols=4, panel_wh=(320, 240)))


# --------------------------------------------------------------------------------------------
# runs


@dataclass(frozen=True)
class TrainResult:
    """A finished run: its folder, the resolved config and the metrics written to metrics.json."""

    run_dir: Path
    config: dict
    metrics: dict


def _free_run_dir(project: Path, name: str) -> Path:
    candidate, k = project / name, 2
    while candidate.exists():
        candidate, k = project / f"{name}-{k}", k + 1
    return candidate


def _ultralytics_args(cfg: dict, run_dir: Path, data_yaml: Path) -> dict:
    args = {k: v for k, v in cfg.items() if k not in _TOOLKIT_KEYS}
    augment = dict(cfg.get("augment") or {})
    albu = augment.pop("albumentations", None)
    args.update(augment)
    args.update({"data": str(data_yaml), "project": str(run_dir.parent), "name": run_dir.name,
                 "exist_ok": True, "task": cfg["task"]})
    if albu:
        args["augmentations"] = build_albumentations(albu)
    return args


def _use_cornell(cfg: dict, names: list[str]) -> bool:
    from toolkit.models import grasp_class_names

    enabled = (cfg.get("cornell") or {}).get("enabled", "auto")
    return bool(enabled) if enabled != "auto" else tuple(names) == grasp_class_names()


def _epochs_completed(results_csv: Path) -> int:
    if not results_csv.is_file():
        return 0
    with results_csv.open(newline="") as fh:
        return sum(1 for _ in csv.DictReader(fh))


def _finish(run_dir: Path, cfg: dict, info: DatasetInfo, ul_metrics, weights: Path) -> dict:
    import ultralytics

    metrics: dict = {"run": run_dir.name, "task": cfg["task"], "names": info.names,
                     "split": "val", "n_val_images": len(info.images["val"]),
                     "epochs_completed": _epochs_completed(run_dir / "results.csv"),
                     "weights": str(weights), "toolkit_version": __version__,
                     "ultralytics_version": ultralytics.__version__}
    if ul_metrics is not None and hasattr(ul_metrics, "box"):
        metrics.update(detection_metrics(ul_metrics, info.names))
    metrics["note"] = "mAP from Ultralytics validation (OBB: ProbIoU matching), not the Cornell metric"
    if _use_cornell(cfg, info.names):
        try:
            metrics["cornell"] = cornell_validation(weights, info.images["val"], int(cfg["imgsz"]),
                                                    float(cfg["cornell"].get("conf", 0.001)), cfg["device"])
        except ImportError as exc:
            metrics["cornell"] = {"skipped": f"needs {exc.name} (not importable)"}
    atomic_write_json(run_dir / "metrics.json", metrics)
    write_curves(run_dir / "results.csv", run_dir / "curves.png")
    return metrics


def _raise_ultralytics_error(exc: Exception, what: str):
    msg = " ".join(str(exc).split()) or type(exc).__name__
    raise UserError(f"{what}: {msg}") from exc


def _load_init(model, weights: Path, task: str, where: str) -> None:
    """Load ``weights`` into ``model`` where layer names and shapes match (Ultralytics' transfer)."""
    from ultralytics import YOLO

    try:
        donor = YOLO(str(weights))
    except Exception as exc:  # a foreign or broken file: one line, not a traceback
        raise UserError(f"{where}: init {weights}: not an Ultralytics checkpoint ({type(exc).__name__})") from None
    if donor.task != task:
        raise UserError(f"{where}: init {weights} is a {donor.task} model, the config's task is {task}")
    model.load(str(weights))


def _check_resumable(last: Path) -> None:
    """A checkpoint can be resumed when it still holds its optimizer state (an unfinished run)."""
    import torch

    ckpt = torch.load(str(last), map_location="cpu", weights_only=False)
    if ckpt.get("optimizer") is None or int(ckpt.get("epoch", -1)) < 0:
        raise UserError(f"{last}: this run finished; nothing to resume (start a new run instead)")


def _skip_ray_tune_callback() -> None:
    """A plain training is no Ray Tune trial: leave out Ultralytics' Ray Tune callback here, so
    that Ray (when installed) is not imported for nothing (its import alone opens sockets:
    urllib3's IPv6 probe). Set in memory only; the user's Ultralytics settings file is untouched.
    ``grasptk tune`` trials run in Ray's worker processes, where the callback stays on."""
    from ultralytics.utils import SETTINGS

    dict.__setitem__(SETTINGS, "raytune", False)  # JSONDict.__setitem__ would write the file


def train(config: dict, where: str = "config", default_name: str = "run", resume: bool = False,
          callbacks: dict | None = None) -> TrainResult:
    """Run (or resume) one training from a config mapping.

    Args:
        config: the raw config (see module docstring).
        where: the config's name for messages.
        default_name: run name when the config gives none.
        resume: continue ``<project>/<name>`` from its ``weights/last.pt``.
        callbacks: Ultralytics event -> callable, added to the model (tests use this).

    Returns:
        TrainResult.
    """
    cfg = resolve_config(config, where, default_name)
    info = validate_dataset(cfg["data"], cfg["task"])
    project = Path(cfg["project"]).expanduser().resolve()
    if resume:
        run_dir = project / cfg["name"]
        last = run_dir / "weights" / "last.pt"
        if not last.is_file():
            raise UserError(f"{last}: nothing to resume (no last.pt in the run folder)")
    else:
        from toolkit.models.ultralytics_adapter import check_local_model

        check_local_model(cfg["model"])
        run_dir = _free_run_dir(project, cfg["name"])
        cfg["name"] = run_dir.name
    run_dir.mkdir(parents=True, exist_ok=True)
    original = yaml.safe_load(Path(cfg["data"]).read_text(encoding="utf-8"))
    data_yaml = run_dir / "data.yaml"
    if not resume:
        atomic_write_text(data_yaml, resolved_data_yaml(info, original))
        saved = dict(cfg, run_dir=str(run_dir), dataset=info.summary(), toolkit_version=__version__)
        if cfg.get("init"):
            saved["init_sha256"] = _sha256(Path(cfg["init"]))
        atomic_write_text(run_dir / "config.yaml", yaml.safe_dump(saved, sort_keys=False))

    from toolkit.models.ultralytics_adapter import import_ultralytics

    import_ultralytics()
    _skip_ray_tune_callback()
    from ultralytics import YOLO

    if resume:
        _check_resumable(run_dir / "weights" / "last.pt")
    model = YOLO(str(run_dir / "weights" / "last.pt") if resume else cfg["model"], task=cfg["task"])
    if model.task != cfg["task"]:
        raise UserError(f"{cfg['model']}: a {model.task} model, but the config's task is {cfg['task']}")
    if cfg.get("init") and not resume:
        _load_init(model, Path(cfg["init"]), cfg["task"], where)
    for event, fn in (callbacks or {}).items():
        model.add_callback(event, fn)
    try:
        if resume:
            ul_metrics = model.train(resume=True, data=str(data_yaml) if data_yaml.is_file() else None)
        else:
            ul_metrics = model.train(**_ultralytics_args(cfg, run_dir, data_yaml))
    except (FileNotFoundError, AssertionError) as exc:
        _raise_ultralytics_error(exc, f"{where}: training failed")
    weights = run_dir / "weights" / "best.pt"
    if not weights.is_file():
        weights = run_dir / "weights" / "last.pt"
    metrics = _finish(run_dir, cfg, info, ul_metrics, weights)
    return TrainResult(run_dir, cfg, metrics)
