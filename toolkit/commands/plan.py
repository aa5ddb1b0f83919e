"""``grasptk plan``: run a registered grasp planner on Cornell scenes or on one point cloud.

Cornell mode writes a predictions file (JSON Lines, one line per scene, best grasp first, planner
extras beside each grasp; a scene the planner cannot handle gets ``"grasps": []`` and a
``"reason"``) and the resolved config next to it (``<stem>.config.json``)::

    grasptk plan --planner features --cornell ROOT [--source labeller|model:PATH]
                 [--split FILE|image|object|legacy --fold K --part test|val|train|all]
                 [--config F] [--set key=value ...] --out predictions.jsonl
                 [--overlays DIR] [--top-k K] [--workers N] [--overwrite] [--no-timing]
                 [--executor local|ray [--address auto|HOST:PORT]]

Resumable: each scene's record is appended to a journal (``.<out name>.partial.jsonl`` beside
``--out``) as soon as it is planned, and the predictions file and its config are written (atomically)
when all are done. A run stopped in any way (Ctrl-C, SIGKILL) and started again with the same
planner, config, root and ``--top-k`` plans only the scenes not yet in the journal, or whose
input files changed since (path, size, modification time; ``--overwrite`` plans everything
again); a re-run after a finished run plans everything again.
Records carry each scene's ``timing_ms``, a measurement that differs from run to run;
``--no-timing`` leaves it out, and a resumed file is then byte-identical to an uninterrupted one.

Without ``--split`` every scene under ROOT is planned. ``--split`` takes a split file written by
``grasptk split`` or a split kind (made on the fly with 5 folds, seed 0). ``--source`` and
``--detector`` set the planner config fields of the same names (2D planners).

Cloud mode calls the planner's ``plan_cloud_file(path, config) -> dict`` and writes the dict as
JSON::

    grasptk plan --planner primitives --cloud FILE --out grasps.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import sys
from collections import Counter
from collections.abc import Callable
from pathlib import Path

import numpy as np

from toolkit.config import add_config_args, to_dict
from toolkit.data import DATA_HELP
from toolkit.errors import UserError
from toolkit.executor import add_executor_args, executor_from_args
from toolkit.io import (
    atomic_write_image,
    atomic_write_json,
    atomic_write_text,
    json_digest,
    remove_stray_temporaries_of,
)
from toolkit.predictions import jsonable, write_predictions

HELP = "run a grasp planner on Cornell scenes (predictions.jsonl) or on a point cloud (--cloud)"



def configure(parser: argparse.ArgumentParser) -> None:
    from toolkit.planners import PLANNERS

    parser.add_argument("--planner", required=True, help=f"one of: {', '.join(PLANNERS)}")
    where = parser.add_mutually_exclusive_group(required=True)
    where.add_argument("--data", "--cornell", dest="cornell", metavar="ROOT", help=DATA_HELP)
    where.add_argument("--cloud", metavar="FILE", help="one point cloud (3D planners)")
    parser.add_argument("--source", default=None,
                        help="2D planners' input: labeller|model:PATH (features), "
                             "geometric|model:PATH (sbconvnet)")
    parser.add_argument("--detector", default=None, metavar="PATH",
                        help="household detector seeding GrabCut (sbconvnet)")
    parser.add_argument("--split", default=None, metavar="S",
                        help="split file or kind (image, object, legacy); default: every scene")
    parser.add_argument("--fold", type=int, default=0, help="fold of the split (default 0)")
    parser.add_argument("--part", default="test", choices=("train", "val", "test", "all"),
                        help="part of the fold (default test)")
    parser.add_argument("--out", required=True, help="predictions.jsonl (Cornell) or grasps.json (cloud)")
    parser.add_argument("--overlays", default=None, metavar="DIR", help="draw the top grasps into DIR")
    parser.add_argument("--top-k", dest="top_k", type=int, default=None,
                        help="grasps written per scene (default: all the planner ranks)")
    parser.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    parser.add_argument("--limit", type=int, default=None, help="plan only the first N scenes")
    parser.add_argument("--no-timing", dest="no_timing", action="store_true",
                        help="leave the per-scene timing_ms out: the file then depends on the input alone "
                             "(byte-identical across runs, diffable)")
    parser.add_argument("--overwrite", action="store_true",
                        help="plan every scene again (by default a re-run with the same planner, config "
                             "and root reuses the scenes an earlier or stopped run finished)")
    add_executor_args(parser)
    add_config_args(parser)


# --------------------------------------------------------------------------------------------
# config and scene selection


def resolve_planner_config(cls: type, args: argparse.Namespace):
    """The planner's ``Config`` through :func:`toolkit.planners.run.planner_config` (the path
    ``eval --planner`` takes too): shipped default or --config < --source/--detector < --set."""
    from toolkit.planners.run import planner_config

    fields = {f.name for f in dataclasses.fields(cls.Config)}
    cli = {"source": getattr(args, "source", None), "detector": getattr(args, "detector", None)}
    for key, value in cli.items():
        if value is not None and key not in fields:
            raise UserError(f"--{key} does not apply to planner {cls.name!r} (its options: "
                            f"{', '.join(sorted(fields))})")
    return planner_config(cls.name, getattr(args, "config", None), getattr(args, "overrides", None),
                          {k: v for k, v in cli.items() if k in fields})


# --------------------------------------------------------------------------------------------
# planning


def plan_records(planner_name: str, root: str, ids: list[str], config, top_k: int | None = None,
                 workers: int = 1, executor=None, stats=None,
                 on_record: Callable[[dict], None] | None = None, timing: bool = True) -> list[dict]:
    """Predictions records (JSON-ready) for ``ids``, in order.

    The scene loop is :func:`toolkit.planners.run.plan_scenes` (shared with ``eval`` and the demo):
    a scene that raises gets an empty grasp list and the error as its ``reason``. ``on_record``
    receives each record as soon as its scene is planned. ``timing=False`` leaves the per-scene
    ``timing_ms`` out, so that the records depend on the input alone (byte-identical across runs).
    """
    from toolkit.planners.run import plan_scenes

    def record(image_id: str, result) -> dict:
        rec = jsonable(result.to_record(image_id, top_k))
        if not timing:
            rec.pop("timing_ms", None)
        return rec

    def each(image_id: str, result) -> None:
        if on_record is not None:
            on_record(record(image_id, result))

    results = plan_scenes(planner_name, root, ids, config, workers=workers,
                          progress=sys.stderr.isatty(), executor=executor, stats=stats, on_result=each)
    return [record(i, results[i]) for i in ids]


# --------------------------------------------------------------------------------------------
# resuming: a journal of finished scenes beside the output


def plan_key(planner: str, config, root: str, top_k: int | None, timing: bool = True) -> str:
    """Digest of what determines a scene's record (a resumed run must match it): the planner,
    its config, the root, the model files the config names and the root's camera calibration
    (each by path, size and modification time: a retrained model at the same path plans again)."""
    from toolkit import __version__
    from toolkit.cornell.camera import CALIBRATION_FILE
    from toolkit.io import files_digest
    from toolkit.planners.run import model_paths

    files = files_digest([*model_paths(config), Path(root) / CALIBRATION_FILE])
    return json_digest({"planner": planner, "config": to_dict(config), "root": str(Path(root).resolve()),
                        "top_k": top_k, "timing": timing, "files": files, "toolkit_version": __version__})


def journal_path(out: Path) -> Path:
    """``.<name>.partial.jsonl`` beside ``out``: a header line ``{"plan_key"}``, then one line per
    finished scene, appended as each is planned (a torn last line is ignored): its record with
    ``"_inputs"``, the digest of the files it was planned from."""
    return out.with_name(f".{out.name}.partial.jsonl")


def _read_jsonl(path: Path) -> list:
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return []
    rows = []
    for line in text.split("\n"):
        try:
            rows.append(json.loads(line))
        except ValueError:  # the line a killed run was writing
            continue
    return rows


def finished_records(out: Path, key: str, inputs: dict[str, str]) -> dict[str, dict]:
    """Records a stopped run of plan ``key`` journaled, by image id, for the scenes whose input
    files are those it planned (``inputs``: image id -> :meth:`Scene.inputs_digest`; an edited,
    replaced or removed file is planned again). A finished run's output is not reused: a re-run
    after it plans again."""
    rows = _read_jsonl(journal_path(out))
    if not rows or not isinstance(rows[0], dict) or rows[0].get("plan_key") != key:
        return {}
    done = {}
    for r in rows[1:]:
        if isinstance(r, dict) and isinstance(r.get("image"), str) and r.get("_inputs") == inputs.get(r["image"]):
            done[r["image"]] = {k: v for k, v in r.items() if k != "_inputs"}
    return done


class _Journal:
    """Appends each finished scene's record, with its inputs' digest, to :func:`journal_path`
    (flushed per line)."""

    def __init__(self, out: Path, key: str, keep: list[dict], inputs: dict[str, str]) -> None:
        self.path, self.inputs = journal_path(out), inputs
        atomic_write_text(self.path, "".join(json.dumps(r, allow_nan=False) + "\n"
                                             for r in [{"plan_key": key}, *map(self._line, keep)]))
        self.fh = open(self.path, "a", encoding="utf-8")  # noqa: SIM115 - closed by close()

    def _line(self, record: dict) -> dict:
        return {**record, "_inputs": self.inputs.get(record["image"])}

    def add(self, record: dict) -> None:
        self.fh.write(json.dumps(self._line(record), allow_nan=False) + "\n")
        self.fh.flush()

    def close(self, remove: bool) -> None:
        self.fh.close()
        if remove:
            self.path.unlink(missing_ok=True)


# --------------------------------------------------------------------------------------------
# overlays


def draw_overlay(rgb: np.ndarray, record: dict, top_k: int = 3) -> np.ndarray:
    """BGR image with the record's top grasps: best in green, the rest in blue (closing edge in
    red), contacts as yellow dots, the scene id and branch (or reason) as a caption."""
    from toolkit.geometry import Grasp2D
    from toolkit.viz.draw import caption, draw_points, draw_rectangles

    img = np.ascontiguousarray(rgb[:, :, ::-1]).copy()
    grasps = record.get("grasps", [])[:top_k]
    for rank in range(len(grasps) - 1, -1, -1):
        g = grasps[rank]
        draw_rectangles(img, Grasp2D.from_dict(g).corners(), (0, 200, 0) if rank == 0 else (255, 120, 0),
                        2 if rank == 0 else 1, first_edge_colour=(0, 0, 255), first_edge_extra_px=0)
        draw_points(img, [c for c in g.get("contacts") or [] if c is not None], (0, 255, 255), 3.0)
    label = record.get("reason") or (grasps[0].get("branch") or grasps[0].get("grasp_type") or ""
                                     if grasps else "")
    return caption(img, f"{record['image']} {label}", (8, 20))


# --------------------------------------------------------------------------------------------
# the command


def _config_path(out: Path) -> Path:
    stem = out.name[: -len(out.suffix)] if out.suffix else out.name
    return out.with_name(f"{stem}.config.json")


def _run_cloud(cls, cfg, args) -> int:
    from toolkit import __version__

    planner = cls()
    if not hasattr(planner, "plan_cloud_file"):
        raise UserError(f"planner {cls.name!r} does not plan point clouds (use --cornell)")
    cloud = Path(args.cloud)
    if not cloud.is_file():
        raise UserError(f"{cloud}: point cloud file not found")
    result = planner.plan_cloud_file(cloud, cfg)
    for w in result.get("warnings", []):
        print(f"warning: {cloud}: {w}", file=sys.stderr)
    out = Path(args.out)
    atomic_write_json(out, jsonable(result))
    atomic_write_json(_config_path(out), {"planner": cls.name, "cloud": str(cloud),
                                          "config": to_dict(cfg), "toolkit_version": __version__})
    print(f"wrote {out}")
    return 0


def _summary(records: list[dict]) -> list[str]:
    n = len(records)
    empty = [r for r in records if not r["grasps"]]
    lines = [f"planned {n} scene(s): {n - len(empty)} with grasps, {len(empty)} without"]
    reasons = Counter(r.get("reason", "") for r in empty)
    lines += [f"  {count} x {reason}" for reason, count in reasons.most_common(5)]
    stages: dict[str, list[float]] = {}
    for r in records:
        for k, v in (r.get("timing_ms") or {}).items():
            if v is not None:
                stages.setdefault(k, []).append(float(v))
    if stages:
        lines.append("median ms: " + ", ".join(f"{k} {statistics.median(v):.1f}"
                                                for k, v in stages.items()))
    return lines


def run(args: argparse.Namespace) -> int:
    from toolkit import __version__
    from toolkit.planners import get_planner

    cls = get_planner(args.planner)
    cfg = resolve_planner_config(cls, args)
    if args.workers < 1:
        raise UserError("--workers must be >= 1")
    if args.top_k is not None and args.top_k < 1:
        raise UserError("--top-k must be >= 1")
    if args.cloud:
        return _run_cloud(cls, cfg, args)
    if args.out and Path(args.out).is_dir():
        raise UserError(f"--out {args.out}: a folder; give the predictions file's path (e.g. {args.out}/predictions.jsonl)")

    from toolkit.data import open_dataset

    ds = open_dataset(args.cornell)
    from toolkit.cornell.splits import select_ids

    ids = select_ids(ds, args.split, args.fold, args.part)
    if args.limit is not None:
        ids = ids[: max(0, args.limit)]
    if not ids:
        where = f" by {args.split} fold {args.fold} part {args.part}" if args.split else ""
        raise UserError(f"{args.cornell}: no scenes selected{where}")
    from toolkit.executor import ExecutorStats

    stats = ExecutorStats()
    out = Path(args.out)
    key = plan_key(cls.name, cfg, str(args.cornell), args.top_k, timing=not args.no_timing)
    remove_stray_temporaries_of(out, _config_path(out), journal_path(out))
    from toolkit.planners.run import check_models

    check_models(cfg)  # a bad model file stops the run before its journal is written
    inputs = {i: ds.scene(i).inputs_digest() for i in ids}  # before planning: edits meanwhile are redone
    done = {} if args.overwrite else finished_records(out, key, inputs)
    kept = [done[i] for i in ids if i in done]
    todo = [i for i in ids if i not in done]
    if kept:
        print(f"resuming: {len(kept)} of {len(ids)} scene(s) already planned ({len(todo)} to go)", file=sys.stderr)
    journal = _Journal(out, key, kept, inputs)
    try:
        fresh = plan_records(cls.name, str(args.cornell), todo, cfg, args.top_k, args.workers,
                             executor_from_args(args), stats, on_record=journal.add,
                             timing=not args.no_timing) if todo else []
        by_id = {**{r["image"]: r for r in kept}, **{r["image"]: r for r in fresh}}
        records = [by_id[i] for i in ids]
        write_predictions(out, [json.dumps(r, allow_nan=False) for r in records])
        atomic_write_json(_config_path(out), {
            "planner": cls.name, "config": to_dict(cfg), "cornell": str(args.cornell),
            "split": args.split, "fold": args.fold if args.split else None,
            "part": args.part if args.split else "all", "top_k": args.top_k, "n_scenes": len(ids),
            "toolkit_version": __version__})
    except BaseException:
        journal.close(remove=False)  # what is finished stays for the next run
        raise
    journal.close(remove=True)
    if args.overlays:
        odir = Path(args.overlays)
        for image_id, rec in zip(ids, records):
            try:
                rgb = ds.scene(image_id).rgb()
            except Exception as exc:  # noqa: BLE001 - an unreadable image skips its overlay
                print(f"overlay {image_id}: {exc}", file=sys.stderr)
                continue
            atomic_write_image(odir / f"{image_id}.png", draw_overlay(rgb, rec, args.top_k or 3))
    for line in _summary(records):
        print(line)
    if args.executor != "local" or stats.n_worker_deaths:
        print(f"executor: {stats.summary()}")
    print(f"wrote {out}")
    return 0
