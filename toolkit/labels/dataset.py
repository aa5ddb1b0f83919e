"""The common Ultralytics-layout writer behind ``grasptk convert edges|objects|grasps``.

Output layout (``DIR``)::

    images/{train,val,test}/pcdXXXX.png   hard link to (or copy of) the scene's r.png
    labels/{train,val,test}/pcdXXXX.txt   YOLO-OBB (edges, grasps) or YOLO detect (objects) lines
    labelTxt/{train,val,test}/pcdXXXX.txt DOTA lines, with --format dota
    overlays/pcdXXXX.png, overlays/contact_sheet.png   with --overlays
    data.yaml                             absolute ``path``, ``train``, ``val``, ``test``, ``names``
    manifest.json                         scenes, skipped inputs with reasons, config, version
    .records/pcdXXXX.json                 per-scene results (resume bookkeeping)

Per-scene work is one pure, picklable function, :func:`convert_scene` of a :class:`SceneTask`, run
by :mod:`toolkit.executor` (a local process pool, or Ray tasks with ``--executor ray``; the same
files either way). Each scene
writes its image, label, optional DOTA/overlay files and finally its record, every file
atomically; a scene counts as finished when its record exists, was made with the same kind and
configuration from the same input files (their paths, sizes and modification times: an edited
label file, a replaced image or another root's scenes are converted again), and its label and
image files are present. Re-running therefore skips finished
scenes (``--overwrite`` redoes them), whichever executor wrote them. A scene that fails (unreadable
image, malformed cpos, no object mask, files that cannot be written: a full disk, a read-only
folder; a task that raised, a worker that died more often than the executor retries) is listed in
``manifest["skipped"]`` with the reason, and what it had written is removed; ``--strict`` stops at
the first. Ctrl-C, or any error that stops the run, writes a manifest of what is finished, marked
``"interrupted": true`` (with ``"error"``). A run killed outright (SIGKILL) resumes the same way,
byte for byte; the temporary files it left are removed first.

Parts: from a split file (``--split S --fold k``: :func:`toolkit.cornell.splits.load_split`), or a
seeded image-wise default (``split.val_fraction``/``split.test_fraction``/``split.seed``, 80/10/10);
``--part all`` puts every scene into ``train`` (``data.yaml``'s ``val`` then points at train, since
Ultralytics needs one).
"""

from __future__ import annotations

import json
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from toolkit import __version__
from toolkit.config import num, to_dict
from toolkit.errors import InputFileError, UserError
from toolkit.geometry import format_obb_line
from toolkit.io import (
    atomic_write_bytes,
    atomic_write_json,
    atomic_write_text,
    json_digest,
    remove_stray_temporaries,
)
from toolkit.labels.edges import FEATURE_CLASS_NAMES, EdgeConfig, extract_features
from toolkit.labels.grasps import GRASP_CLASS_NAMES, grasp_to_obb
from toolkit.labels.objects import HouseholdMap, load_class_map, mask_box_xyxy, yolo_detect_line
from toolkit.segment import SegmentConfig, segment_image_mask

__all__ = ["KINDS", "PARTS", "SplitDefaults", "ConvertConfig", "SceneTask", "convert_scene",
           "assign_parts", "run_conversion", "class_names", "read_manifest", "config_hash"]

KINDS = ("edges", "objects", "grasps")
PARTS = ("train", "val", "test")


@dataclass(frozen=True)
class SplitDefaults:
    """The seeded image-wise default split (used without ``--split``)."""

    val_fraction: float = num(0.1, 0.0, 0.9)
    test_fraction: float = num(0.1, 0.0, 0.9)
    seed: int = num(0, 0, None)


@dataclass(frozen=True)
class ConvertConfig:
    """Everything ``grasptk convert`` reads from ``configs/convert/*.yaml``.

    Attributes:
        segment: segmentation thresholds.
        edges: feature-extraction thresholds.
        split: default split when no split file is given.
        class_map: household class map YAML ('' = ``datasets/household.yaml``).
        images: ``link`` (hard link, copy when linking fails) or ``copy``.
        contact_sheet_max: overlays shown on the contact sheet.
        thumb_px: contact-sheet thumbnail width.
    """

    segment: SegmentConfig = field(default_factory=SegmentConfig)
    edges: EdgeConfig = field(default_factory=EdgeConfig)
    split: SplitDefaults = field(default_factory=SplitDefaults)
    class_map: str = ""
    images: str = "link"
    contact_sheet_max: int = num(48, 0, 100_000)
    thumb_px: int = num(240, 16, 4096)

    def __post_init__(self) -> None:
        if self.images not in ("link", "copy"):
            raise ValueError(f"images must be 'link' or 'copy', got {self.images!r}")


def config_hash(kind: str, cfg: ConvertConfig, extra: dict | None = None) -> str:
    """Short digest of what determines a scene's labels (resume invalidates on change)."""
    return json_digest({"kind": kind, "config": to_dict(cfg), "extra": extra or {}})


def class_names(kind: str, class_map: HouseholdMap | None = None) -> list[str]:
    """Class names of a dataset kind, in id order."""
    if kind == "edges":
        return list(FEATURE_CLASS_NAMES)
    if kind == "grasps":
        return list(GRASP_CLASS_NAMES)
    return list((class_map or HouseholdMap.single()).classes)


# --------------------------------------------------------------------------------------------
# parts


def assign_parts(ids: list[str], split_path: str | None = None, fold: int = 0, part: str = "split",
                 defaults: SplitDefaults | None = None) -> tuple[dict[str, str], list[str]]:
    """Which part each scene goes to.

    Args:
        ids: the dataset's image ids.
        split_path: a saved split file, or None for the seeded image-wise default.
        fold: the split's fold.
        part: ``split`` (all three parts), ``train``/``val``/``test`` (only that part) or ``all``
            (every id into ``train``).
        defaults: default-split fractions and seed.

    Returns:
        ``({image_id: part}, warnings)``.
    """
    d = defaults or SplitDefaults()
    warnings: list[str] = []
    if part == "all":
        return {i: "train" for i in ids}, warnings
    if part not in ("split", *PARTS):
        raise UserError(f"unknown part {part!r}; valid: split, train, val, test, all")
    out: dict[str, str] = {}
    if split_path:
        from toolkit.cornell.splits import load_split

        split = load_split(split_path)
        known = set(ids)
        for p in PARTS:
            members = split.part(fold, p)
            missing = [i for i in members if i not in known]
            if missing:
                warnings.append(f"split {split_path} fold {fold} {p}: {len(missing)} id(s) not in the "
                                f"dataset (first {missing[0]})")
            out.update({i: p for i in members if i in known})
        unused = len(known) - len(out)
        if unused:
            warnings.append(f"{unused} scene(s) are in no part of the split and were not converted")
    else:
        order = sorted(ids)
        perm = np.random.default_rng(d.seed).permutation(len(order))
        n = len(order)
        n_test = int(round(d.test_fraction * n))
        n_val = int(round(d.val_fraction * n))
        for rank, k in enumerate(perm):
            out[order[k]] = "test" if rank < n_test else ("val" if rank < n_test + n_val else "train")
    if part in PARTS:
        out = {i: p for i, p in out.items() if p == part}
    return dict(sorted(out.items())), warnings


# --------------------------------------------------------------------------------------------
# per scene


@dataclass(frozen=True)
class SceneTask:
    """Everything one scene's conversion needs; picklable (scenes pickle as paths).

    Attributes:
        kind: ``edges``, ``objects`` or ``grasps``.
        scene: a :class:`toolkit.cornell.Scene`.
        part: ``train``, ``val`` or ``test``.
        out: dataset folder.
        config: the resolved config.
        config_hash: digest stored in the record (resume check).
        class_map: household map (objects only; None = single class ``object``).
        overlays: also draw ``overlays/<id>.png``.
        dota: also write DOTA lines.
        overwrite: redo even if finished.
    """

    kind: str
    scene: object
    part: str
    out: str
    config: ConvertConfig
    config_hash: str
    class_map: HouseholdMap | None = None
    overlays: bool = False
    dota: bool = False
    overwrite: bool = False


def _paths(out: Path, part: str, image_id: str) -> dict[str, Path]:
    return {"image": out / "images" / part / f"{image_id}.png",
            "label": out / "labels" / part / f"{image_id}.txt",
            "dota": out / "labelTxt" / part / f"{image_id}.txt",
            "overlay": out / "overlays" / f"{image_id}.png",
            "record": out / ".records" / f"{image_id}.json"}


def _finished(task: SceneTask, paths: dict[str, Path], inputs_digest: str) -> dict | None:
    """The stored record when the scene is already done with the same kind and config, from the
    same input files (``inputs_digest``: :meth:`toolkit.cornell.reader.Scene.inputs_digest`)."""
    if task.overwrite or not paths["record"].is_file():
        return None
    try:
        rec = json.loads(paths["record"].read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if (rec.get("config_hash") != task.config_hash or rec.get("part") != task.part
            or rec.get("inputs_digest") != inputs_digest):
        return None
    needed = [paths["image"], paths["label"]] + ([paths["dota"]] if task.dota else []) \
        + ([paths["overlay"]] if task.overlays else [])
    return rec if all(p.is_file() for p in needed) else None


def _place_image(src: Path, dst: Path, mode: str) -> None:
    """Hard-link (or copy) ``src`` to ``dst`` atomically, replacing what is there."""
    dst.parent.mkdir(parents=True, exist_ok=True)
    if mode == "link":
        try:
            if dst.exists() and os.path.samefile(src, dst):
                return  # already this file (a re-run with --overwrite)
        except OSError:
            pass
        tmp = dst.with_name(f".{dst.name}.{os.getpid()}.lnk.tmp")  # a stray one: io.remove_stray_temporaries
        try:
            tmp.unlink(missing_ok=True)
            os.link(src, tmp)
            os.replace(tmp, dst)
            return
        except OSError:
            pass
        finally:  # rename() between two links of one file does nothing and would leave tmp behind
            tmp.unlink(missing_ok=True)
    atomic_write_bytes(dst, Path(src).read_bytes())


def _remove_stale(out: Path, part: str, image_id: str) -> None:
    """Drop files of this scene left in other parts by an earlier run with another split."""
    for p in PARTS:
        if p == part:
            continue
        for sub, ext in (("images", ".png"), ("labels", ".txt"), ("labelTxt", ".txt")):
            (out / sub / p / f"{image_id}{ext}").unlink(missing_ok=True)


def _depth_warnings(scene, seg) -> dict:
    """``{"label_warnings": [...]}`` when the scene's depth file is unusable
    (:func:`toolkit.cornell.validate.check_depth`: another size than the image, no valid value)
    and the mask came from another cue; else ``{}``."""
    from toolkit.cornell.validate import check_depth

    path = scene.files.depth
    if path is None or seg.source == "depth":
        return {}
    try:
        check_depth(scene, path)
    except InputFileError as exc:
        return {"label_warnings": [f"{exc}; the mask came from {seg.source}"]}
    return {}


def _labels_edges(task: SceneTask, rgb: np.ndarray):
    seg = segment_image_mask(task.scene, task.config.segment, rgb=rgb)
    if seg.source == "none":
        tried = ", ".join(f"{k}: {v}" for k, v in seg.info.get("tried", {}).items())
        raise ValueError(f"no object mask found ({tried})")
    boxes = extract_features(seg.mask, task.config.edges)
    items = [(b.class_id, b.corners()) for b in boxes]
    return items, seg, _depth_warnings(task.scene, seg)


def _labels_objects(task: SceneTask, rgb: np.ndarray):
    seg = segment_image_mask(task.scene, task.config.segment, rgb=rgb)
    box = mask_box_xyxy(seg.mask) if seg.source != "none" else None
    if box is None:
        tried = ", ".join(f"{k}: {v}" for k, v in seg.info.get("tried", {}).items())
        raise ValueError(f"no object mask found ({tried})")
    cmap = task.class_map or HouseholdMap.single()
    obj = getattr(task.scene, "object", None)
    category = getattr(obj, "category", None)
    cls, mapped = cmap.class_of(category) if task.class_map is not None else (0, True)
    extra = {"category": category, "class": cmap.classes[cls], **_depth_warnings(task.scene, seg)}
    if task.class_map is not None and not mapped:
        extra["unmapped_category"] = True
    x0, y0, x1, y1 = box
    corners = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    return [(cls, corners, box)], seg, extra


def _labels_grasps(task: SceneTask, rgb: np.ndarray):
    """The positive rectangles as OBB items; ``label_warnings`` name what was left out: a
    rectangle whose centre lies outside the image (a wrong image or a corrupt coordinate: a label
    clipped to the image would be garbage), rectangles dropped for a NaN corner, or no positive
    rectangle at all."""
    src = task.scene.positives_path()
    where = str(src) if src is not None else f"{task.scene.id} (no grasps file)"
    h, w = rgb.shape[:2]
    rects = task.scene.rects("cpos")
    items, warnings = [], []
    for k, g in enumerate(task.scene.positives()):
        if not (0.0 <= g.x <= w and 0.0 <= g.y <= h):
            warnings.append(f"{where}: rectangle {k + 1} centred at ({g.x:.1f}, {g.y:.1f}) lies outside "
                            f"the {w} x {h} image; left out")
            continue
        items.append(grasp_to_obb(g))
    if rects is not None and rects.dropped_nan:
        warnings.append(f"{where}: {rects.dropped_nan} rectangle(s) with a NaN corner left out")
    if not items:
        warnings.append(f"{where}: no positive rectangle; the scene's label file is empty")
    return items, None, {"label_warnings": warnings} if warnings else {}


_LABELLERS = {"edges": _labels_edges, "objects": _labels_objects, "grasps": _labels_grasps}


def _roi_xyxy(corners: list[np.ndarray], mask: np.ndarray | None) -> list[float] | None:
    """Bounding box ``x0, y0, x1, y1`` of the labels and the mask (for contact-sheet crops)."""
    pts = [np.asarray(c).reshape(-1, 2) for c in corners]
    if mask is not None and mask.any():
        ys, xs = np.nonzero(mask)
        pts.append(np.array([[xs.min(), ys.min()], [xs.max() + 1, ys.max() + 1]], dtype=np.float64))
    if not pts:
        return None
    allp = np.vstack(pts)
    return [float(v) for v in (*allp.min(axis=0), *allp.max(axis=0))]


def _write_scene(task: SceneTask, paths: dict[str, Path], rgb: np.ndarray, items: list, seg, extra: dict,
                 names: list[str], lines: list[str], counts: dict, inputs_digest: str) -> dict:
    """Write one converted scene's files, its record last (the resume marker); returns the record."""
    from toolkit.labels.review import dota_line, draw_overlay

    out = Path(task.out)
    image_id = task.scene.id
    src = task.scene.files.rgb
    _remove_stale(out, task.part, image_id)
    _place_image(Path(src), paths["image"], task.config.images)
    atomic_write_text(paths["label"], "".join(f"{ln}\n" for ln in lines))
    if task.dota:
        atomic_write_text(paths["dota"], "".join(f"{dota_line(c, names[cls])}\n" for cls, c, *_ in items))
    if task.overlays:
        from toolkit.io import atomic_write_image

        mask = seg.mask if seg is not None else None
        atomic_write_image(paths["overlay"], draw_overlay(rgb, [(names[cls], c) for cls, c, *_ in items],
                                                          mask, title=f"{image_id} {task.kind}"))
    roi = _roi_xyxy([c for _, c, *_ in items], seg.mask if seg is not None else None)
    record = {"part": task.part, "image": str(paths["image"].relative_to(out)),
              "label": str(paths["label"].relative_to(out)),
              "mask_source": seg.source if seg is not None else None,
              "counts": counts, **extra, "config_hash": task.config_hash, "inputs_digest": inputs_digest,
              "roi_xyxy": roi}
    atomic_write_json(paths["record"], record)
    return record


def _remove_outputs(paths: dict[str, Path]) -> None:
    """Remove what a scene whose writing failed had written (no image without its label)."""
    for key in ("record", "label", "dota", "overlay", "image"):
        try:
            paths[key].unlink(missing_ok=True)
        except OSError:
            pass


def convert_scene(task: SceneTask) -> dict:
    """Convert one scene (module docstring); never raises for bad input.

    Returns:
        ``{"scene", "status": "done"|"resumed"|"skipped", "record" | "reason"}``.
    """
    image_id = task.scene.id
    out = Path(task.out)
    paths = _paths(out, task.part, image_id)
    inputs = task.scene.inputs_digest()  # before reading: an edit made meanwhile is redone next time
    rec = _finished(task, paths, inputs)
    if rec is not None:
        return {"scene": image_id, "status": "resumed", "record": rec}
    try:
        src = getattr(task.scene.files, "rgb", None)
        if src is None:
            raise ValueError("no r.png image")
        rgb = task.scene.rgb()
        h, w = rgb.shape[:2]
        items, seg, extra = _LABELLERS[task.kind](task, rgb)
    except (InputFileError, ValueError, OSError) as exc:
        return {"scene": image_id, "status": "skipped", "reason": str(exc)}
    names = class_names(task.kind, task.class_map)
    lines = [format_obb_line(cls, corners, w, h) if task.kind != "objects"
             else yolo_detect_line(cls, item[0], w, h)
             for cls, corners, *item in items]
    counts = {n: 0 for n in names} if task.kind != "objects" else {}
    for cls, *_ in items:
        counts[names[cls]] = counts.get(names[cls], 0) + 1
    try:
        record = _write_scene(task, paths, rgb, items, seg, extra, names, lines, counts, inputs)
    except OSError as exc:  # disk full, read-only folder...: this scene is skipped, the run goes on
        _remove_outputs(paths)
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        return {"scene": image_id, "status": "skipped",
                "reason": f"cannot write {where}{exc.strerror or exc}"}
    return {"scene": image_id, "status": "done", "record": record}


# --------------------------------------------------------------------------------------------
# whole dataset


def read_manifest(out: str | Path) -> dict | None:
    """The dataset's ``manifest.json`` or None."""
    p = Path(out) / "manifest.json"
    try:
        return json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def _write_data_yaml(out: Path, names: list[str], parts_used: set[str]) -> None:
    data = {"path": str(out.resolve()), "train": "images/train",
            "val": "images/val" if "val" in parts_used else "images/train"}
    if "test" in parts_used:
        data["test"] = "images/test"
    data["names"] = {i: n for i, n in enumerate(names)}
    for p in PARTS:
        if p in parts_used or p == "train":
            (out / "images" / p).mkdir(parents=True, exist_ok=True)
            (out / "labels" / p).mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "data.yaml", yaml.safe_dump(data, sort_keys=False))


def _convert_item(shared: dict, item: tuple) -> dict:
    """Executor task: ``item = (scene, part)``, ``shared`` the :class:`SceneTask` fields common to all."""
    scene, part = item
    return convert_scene(SceneTask(scene=scene, part=part, **shared))


def _skipped(item: tuple, reason: str) -> dict:
    """The result of a scene whose task raised or whose worker died too often."""
    return {"scene": item[0].id, "status": "skipped", "reason": reason}


def _iterate(shared: dict, items: list[tuple], executor, progress: bool, desc: str, stats=None):
    """Yield :func:`convert_scene` results in scene order on ``executor`` (:mod:`toolkit.executor`)."""
    from toolkit.executor import map_ordered

    return map_ordered(_convert_item, items, shared=shared, spec=executor, on_error=_skipped,
                       progress=progress, desc=desc, unit="scene", stats=stats,
                       start_method="fork" if hasattr(os, "fork") else None)


def run_conversion(kind: str, cornell_root: str | Path, out: str | Path, config: ConvertConfig | None = None,
                   split: str | None = None, fold: int = 0, part: str = "split", workers: int = 1,
                   overwrite: bool = False, strict: bool = False, overlays: bool = False,
                   fmt: str = "yolo", progress: bool = False, executor=None, stats=None) -> dict:
    """Convert a Cornell-layout root into a label dataset (module docstring).

    Args:
        kind: ``edges``, ``objects`` or ``grasps``.
        cornell_root: dataset root.
        out: output folder.
        config: resolved config.
        split, fold, part: see :func:`assign_parts`.
        workers: worker processes (1 = in this process); ignored when ``executor`` is given.
        overwrite: redo finished scenes.
        strict: raise :class:`UserError` on the first bad scene.
        overlays: draw overlays and a contact sheet.
        fmt: ``yolo`` or ``dota`` (DOTA is written in addition to the YOLO labels).
        progress: show a tqdm bar.
        executor: a :class:`toolkit.executor.ExecutorSpec` (local pool or Ray); the outputs do
            not depend on it. A task that raises, or whose worker died more often than the
            executor retries, is a skipped scene with the reason.
        stats: a :class:`toolkit.executor.ExecutorStats` to fill (what ran where).

    Returns:
        The manifest (also written to ``out/manifest.json``).

    Raises:
        UserError: bad arguments, unreadable root, and with ``strict`` any bad scene.
        KeyboardInterrupt: after writing a manifest of the scenes finished so far, marked
            ``"interrupted": true``; running the command again resumes.
    """
    from toolkit.data import open_dataset
    from toolkit.executor import ExecutorSpec

    if kind not in KINDS:
        raise UserError(f"unknown conversion {kind!r}; valid: {', '.join(KINDS)}")
    if fmt not in ("yolo", "dota"):
        raise UserError(f"unknown format {fmt!r}; valid: yolo, dota")
    cfg = config or ConvertConfig()
    out = Path(out)
    ds = open_dataset(cornell_root)
    warnings: list[str] = list(getattr(ds, "warnings", []) or [])
    class_map = None
    if kind == "objects":
        objects = ds.objects
        if objects:
            class_map = load_class_map(cfg.class_map or None)
        else:
            warnings.append("no z.txt: every object is the single class 'object'")
    parts, split_warnings = assign_parts(list(ds.ids), split, fold, part, cfg.split)
    warnings += split_warnings
    digest = config_hash(kind, cfg, {"class_map": to_dict(class_map) if class_map else None})
    shared = {"kind": kind, "out": str(out), "config": cfg, "config_hash": digest, "class_map": class_map,
              "overlays": overlays, "dota": fmt == "dota", "overwrite": overwrite}
    items = [(ds.scene(i), p) for i, p in parts.items()]
    executor = executor or ExecutorSpec("local", max(1, int(workers)))
    out.mkdir(parents=True, exist_ok=True)
    remove_stray_temporaries(out)  # a killed run's half-written files
    previous = read_manifest(out) or {}
    scenes: dict[str, dict] = {}
    skipped: list[dict] = []
    rois: dict[str, list[float] | None] = {}
    resumed = 0
    results = _iterate(shared, items, executor, progress, f"convert {kind}", stats)
    try:
        for res in results:
            if res["status"] == "skipped":
                if strict:
                    raise UserError(f"{res['scene']}: {res['reason']}")
                skipped.append({"scene": res["scene"], "reason": res["reason"]})
                continue
            resumed += res["status"] == "resumed"
            rec = {k: v for k, v in res["record"].items() if k not in ("config_hash", "inputs_digest", "roi_xyxy")}
            scenes[res["scene"]] = rec
            rois[res["scene"]] = res["record"].get("roi_xyxy")
    except BaseException as exc:  # Ctrl-C, --strict, a failure on this side: keep what is finished
        results.close()  # stops the executor's work first
        manifest = _manifest(out, kind, cornell_root, split, fold, part, fmt, cfg, class_map, scenes, skipped,
                             warnings, resumed, previous, overwrite)
        manifest.update(interrupted=True, n_pending=len(items) - len(scenes) - len(skipped))
        if not isinstance(exc, KeyboardInterrupt):
            manifest["error"] = f"{type(exc).__name__}: {exc}"[:500]
        try:
            atomic_write_json(out / "manifest.json", manifest)
        except OSError as write_exc:  # e.g. the disk is full: the first error is the one to report
            print(f"warning: {out / 'manifest.json'}: not written ({write_exc.strerror or write_exc})",
                  file=sys.stderr)
        raise
    finally:
        results.close()
    manifest = _manifest(out, kind, cornell_root, split, fold, part, fmt, cfg, class_map, scenes, skipped,
                         warnings, resumed, previous, overwrite)
    atomic_write_json(out / "manifest.json", manifest)
    if overlays:
        from toolkit.labels.review import contact_sheet

        shown = [i for i in scenes if (out / "overlays" / f"{i}.png").is_file()][: cfg.contact_sheet_max]
        contact_sheet([out / "overlays" / f"{i}.png" for i in shown], out / "overlays" / "contact_sheet.png",
                      cfg.thumb_px, rois=[rois.get(i) for i in shown])
    return manifest


def _manifest(out: Path, kind: str, cornell_root, split, fold: int, part: str, fmt: str, cfg: ConvertConfig,
              class_map, scenes: dict, skipped: list, warnings: list, resumed: int, previous: dict,
              overwrite: bool) -> dict:
    """The manifest of the scenes converted so far (writes data.yaml for their parts)."""
    out_warnings = list(warnings)
    out_warnings += [w for r in scenes.values() for w in r.get("label_warnings", [])]
    names = class_names(kind, class_map)
    unmapped = sorted({r.get("category") for r in scenes.values() if r.get("unmapped_category")})
    if unmapped:
        out_warnings.append(f"{len(unmapped)} categor(ies) not in the class map, labelled "
                            f"{class_map.fallback!r}: {', '.join(map(str, unmapped))}")
    totals = {n: 0 for n in names}
    for r in scenes.values():
        for n, c in r["counts"].items():
            totals[n] = totals.get(n, 0) + c
    _write_data_yaml(out, names, {r["part"] for r in scenes.values()})
    return {
        "source": {"cornell": str(Path(cornell_root).resolve()), "kind": kind,
                   "split": str(split) if split else
                   f"default image-wise (val {cfg.split.val_fraction}, test {cfg.split.test_fraction}, "
                   f"seed {cfg.split.seed})",
                   "fold": fold, "part": part, "format": fmt},
        "names": names,
        "scenes": scenes,
        "skipped": skipped,
        "warnings": out_warnings,
        "counts": totals,
        "n_scenes": len(scenes),
        "n_resumed": resumed,
        "config": to_dict(cfg),
        "toolkit_version": __version__,
        "corrections": previous.get("corrections", []) if not overwrite else [],
    }
