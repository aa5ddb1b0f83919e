"""Training searches: ``grasptk tune CONFIG --space SPACE.yaml --samples N`` on Ray Tune.

The search runs through Ultralytics' own Ray Tune integration (``YOLO.tune(use_ray=True)``,
``ultralytics.utils.tuner.run_ray_tune``): each trial is one Ultralytics training of the CONFIG
(the same config ``grasptk train`` takes, :mod:`toolkit.train`) with the sampled values, reported to
Tune after every epoch and stopped early by Ultralytics' ASHA scheduler (``grace_period`` epochs
before a trial can be stopped). The score is Ultralytics' validation ``metrics/mAP50-95(B)`` on the
config's ``val`` images (ProbIoU matching for OBB; not the Cornell metric). Nothing is downloaded:
models build from their YAML, ``YOLO_OFFLINE=1`` reaches every Ray worker through the job's
runtime environment and Ultralytics' font check is replaced there as in this process.

Search space YAML: one entry per Ultralytics train argument (augmentation keys included, under
their Ultralytics names)::

    lr0: {loguniform: [1.0e-4, 1.0e-2]}
    momentum: {uniform: [0.8, 0.95]}
    degrees: {choice: [0.0, 90.0, 180.0]}
    close_mosaic: {randint: [0, 5]}     # integers lo <= v < hi (Tune's convention)
    batch: 8                             # a plain value is fixed for every trial

Outputs (``<project>/<run>/tune/``, ``tune-2`` ... when that exists; ``<run>`` is the config's
``name``, else its file stem)::

    config.yaml        the resolved base config     space.yaml   the space as given
    data.yaml          the dataset descriptor       trials.csv   one row per trial
    summary.json       metric, best trial, its values and scores, samples, elapsed time
    best.yaml          the base config with the best trial's values: `grasptk train best.yaml`
    runs/ray_tune/     Ray Tune's experiment state (resumable with Tune's tools)
    runs/ray_tune_<trial>/   each trial's Ultralytics run (weights, results.csv)

Ray: without ``address`` a private local Ray (127.0.0.1, ``cpus`` CPUs) is started; with one the
cluster is joined. Ultralytics gives each trial ``min(8, cores - 1)`` CPUs (1 on a 2-core machine)
and no GPU unless the config's device is a CUDA device.
"""

from __future__ import annotations

import csv
import io
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from toolkit import __version__
from toolkit.errors import UserError
from toolkit.io import atomic_write_json, atomic_write_text

__all__ = ["SPACE_KINDS", "SEARCHERS", "METRIC", "load_space", "build_space", "best_config", "TuneResult",
           "run_tune"]

#: sampler name -> number of arguments (None: a list of choices)
SPACE_KINDS: dict[str, int | None] = {"uniform": 2, "loguniform": 2, "randint": 2, "quniform": 3, "choice": None}
#: search algorithm -> the Python module it needs (random needs none)
SEARCHERS: dict[str, str | None] = {"random": None, "optuna": "optuna", "hyperopt": "hyperopt"}
#: the score Ultralytics' tuner maximises, per task
METRIC = {"obb": "metrics/mAP50-95(B)", "detect": "metrics/mAP50-95(B)"}


def load_space(path: str | Path) -> dict[str, Any]:
    """Read and check a search-space YAML (module docstring).

    Returns:
        Key -> ``{"kind": [args]}`` mapping or a fixed value, as written.

    Raises:
        UserError: unreadable file, an unknown Ultralytics argument (with a suggestion), an
            unknown sampler, wrong argument counts or non-numeric bounds; names the file.
    """
    from toolkit.config import load_yaml
    from toolkit.train import _RESERVED, _TOOLKIT_KEYS, _ultralytics_arg_names, _unknown

    p = Path(path)
    raw = load_yaml(p)
    if not raw:
        raise UserError(f"{p}: the search space is empty")
    valid = set(_ultralytics_arg_names()) - set(_RESERVED) - set(_TOOLKIT_KEYS) - {"data", "project", "name"}
    for key, spec in raw.items():
        if key not in valid:
            raise _unknown(str(key), valid, f"{p}")
        if not isinstance(spec, dict):
            continue
        if len(spec) != 1 or next(iter(spec)) not in SPACE_KINDS:
            raise UserError(f"{p}: {key}: expected one of {', '.join(SPACE_KINDS)} (e.g. {{uniform: [0.1, 0.5]}}), "
                            f"got {spec!r}")
        kind, args = next(iter(spec.items()))
        need = SPACE_KINDS[kind]
        if not isinstance(args, list) or not args or (need is not None and len(args) != need):
            raise UserError(f"{p}: {key}: {kind} takes a list of {need if need else 'one or more'} value(s), got {args!r}")
        if kind != "choice":
            if not all(isinstance(a, (int, float)) and not isinstance(a, bool) for a in args):
                raise UserError(f"{p}: {key}: {kind} bounds must be numbers, got {args!r}")
            if not args[0] < args[1] or (kind == "loguniform" and args[0] <= 0):
                raise UserError(f"{p}: {key}: {kind} needs 0 < lo < hi (loguniform) or lo < hi, got {args!r}")
    return raw


def build_space(raw: dict[str, Any]) -> dict[str, Any]:
    """Ray Tune domains (``tune.uniform`` ...) from a checked space mapping."""
    from ray import tune

    out: dict[str, Any] = {}
    for key, spec in raw.items():
        if not isinstance(spec, dict):
            out[key] = spec
            continue
        kind, args = next(iter(spec.items()))
        out[key] = tune.choice(list(args)) if kind == "choice" else getattr(tune, kind)(*args)
    return out


def best_config(raw_config: dict, values: dict[str, Any], name: str) -> dict:
    """The base config (as the user wrote it) with tuned ``values`` set and a new run ``name``.

    Augmentation keys go under ``augment:`` unless the base config has them at the top level,
    so the result passes :func:`toolkit.train.resolve_config` like the base.
    """
    from toolkit.train import AUGMENT_KEYS

    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in raw_config.items()}
    for key, value in values.items():
        if key in AUGMENT_KEYS and key not in raw_config:
            out.setdefault("augment", {})
            out["augment"] = dict(out["augment"] or {}, **{key: value})
        else:
            out[key] = value
    out["name"] = name
    return out


@dataclass(frozen=True)
class TuneResult:
    """What :func:`run_tune` wrote.

    Attributes:
        tune_dir: ``<project>/<run>/tune``.
        best_yaml: the best config, ready for ``grasptk train``.
        summary: the contents of ``summary.json``.
    """

    tune_dir: Path
    best_yaml: Path
    summary: dict


def _native(v):
    """Plain Python values (Tune hands back NumPy scalars) for YAML/JSON."""
    if isinstance(v, dict):
        return {k: _native(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_native(x) for x in v]
    if hasattr(v, "item") and not isinstance(v, (str, bytes)):
        return v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _free_dir(parent: Path, name: str) -> Path:
    candidate, k = parent / name, 2
    while candidate.exists():
        candidate, k = parent / f"{name}-{k}", k + 1
    return candidate


def _ray_env() -> dict:
    """The Ray job's runtime environment: Ultralytics offline in every worker."""
    return {"env_vars": {"YOLO_OFFLINE": "1", "YOLO_AUTOINSTALL": "false", "NO_ALBUMENTATIONS_UPDATE": "1"},
            "worker_process_setup_hook": "toolkit.models.ultralytics_adapter.import_ultralytics"}


def _trials_table(grid, metric: str, space_keys: list[str]) -> list[dict]:
    rows = []
    for r in grid:
        cfg = r.config or {}
        m = r.metrics or {}
        trial = str(m.get("trial_id") or Path(str(r.path)).name)
        rows.append({"trial": trial, "run": f"runs/ray_tune_{trial.split('_')[-1]}",
                     "status": "error" if r.error else "done",
                     "epochs": m.get("epoch") or m.get("training_iteration"),
                     metric: _native(m.get(metric)),
                     **{k: _native(cfg.get(k)) for k in space_keys},
                     "error": (str(r.error).strip().splitlines() or [""])[0][:200] if r.error else ""})
    return rows


def _csv_text(rows: list[dict]) -> str:
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=keys, lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


def run_tune(config: dict, space_file: str | Path, samples: int, where: str = "config", default_name: str = "run",
             grace_period: int = 10, search: str = "random", address: str | None = None,
             cpus: int = 2) -> TuneResult:
    """Search training settings on Ray Tune (module docstring).

    Args:
        config: the raw training config (after ``--set``), as for :func:`toolkit.train.train`.
        space_file: the search-space YAML.
        samples: trials to run.
        where: the config's name for messages.
        default_name: run name when the config has none.
        grace_period: epochs every trial runs before ASHA may stop it.
        search: ``random`` (Tune's random/grid sampler) or a searcher in :data:`SEARCHERS`.
        address: Ray cluster to join; None starts a private local Ray with ``cpus`` CPUs.
        cpus: CPUs of the private local Ray.

    Returns:
        TuneResult.

    Raises:
        UserError: bad config, space or dataset; Ray or the searcher's package missing; no trial
            finished.
    """
    import importlib.util

    from toolkit.executor import ExecutorSpec, connect_ray, require_ray
    from toolkit.train import (
        _ultralytics_args,
        resolve_config,
        resolved_data_yaml,
        validate_dataset,
    )

    if samples < 1:
        raise UserError(f"--samples must be >= 1, got {samples}")
    if search not in SEARCHERS:
        raise UserError(f"unknown search {search!r}; valid: {', '.join(SEARCHERS)}")
    need = SEARCHERS[search]
    if need and importlib.util.find_spec(need) is None:
        raise UserError(f"search {search!r} needs the {need} package: pip install {need}")
    ray = require_ray()
    raw_space = load_space(space_file)
    cfg = resolve_config(config, where, default_name)
    info = validate_dataset(cfg["data"], cfg["task"])
    from toolkit.models.ultralytics_adapter import check_local_model, import_ultralytics

    check_local_model(cfg["model"])
    run_dir = Path(cfg["project"]).expanduser().resolve() / cfg["name"]
    tune_dir = _free_dir(run_dir, "tune")
    tune_dir.mkdir(parents=True)
    original = yaml.safe_load(Path(cfg["data"]).read_text(encoding="utf-8"))
    data_yaml = tune_dir / "data.yaml"
    atomic_write_text(data_yaml, resolved_data_yaml(info, original))
    atomic_write_text(tune_dir / "config.yaml", yaml.safe_dump(
        dict(cfg, dataset=info.summary(), toolkit_version=__version__), sort_keys=False))
    atomic_write_text(tune_dir / "space.yaml", yaml.safe_dump(raw_space, sort_keys=False))

    train_args = _ultralytics_args(cfg, tune_dir / "runs" / "ray_tune", data_yaml)
    for key in raw_space:  # Ultralytics lets fixed train arguments override sampled ones
        train_args.pop(key, None)
    train_args.pop("exist_ok", None)
    metric = METRIC[cfg["task"]]
    gpu = 0 if str(cfg["device"]).lower() in ("cpu", "mps") else 1

    import_ultralytics()
    from ultralytics import YOLO

    started = connect_ray(ExecutorSpec("ray", max(1, int(cpus)), address), runtime_env=_ray_env())
    t0 = time.perf_counter()
    try:
        model = YOLO(cfg["model"], task=cfg["task"])
        grid = model.tune(use_ray=True, iterations=int(samples), space=build_space(raw_space),
                          grace_period=max(1, min(int(grace_period), int(cfg["epochs"]))),
                          gpu_per_trial=gpu, search_alg=None if search == "random" else search, **train_args)
    finally:
        if started and ray.is_initialized():
            ray.shutdown()  # Ultralytics shuts Ray down itself after a search; this covers errors
    elapsed = time.perf_counter() - t0
    rows = _trials_table(grid, metric, list(raw_space))
    atomic_write_text(tune_dir / "trials.csv", _csv_text(rows))
    scored = [r for r in rows if isinstance(r.get(metric), (int, float))]
    if not scored:
        errors = "; ".join(r["error"] for r in rows if r["error"])[:300]
        raise UserError(f"{where}: no trial finished ({len(rows)} tried{': ' + errors if errors else ''}); "
                        f"see {tune_dir / 'trials.csv'}")
    best = max(scored, key=lambda r: r[metric])
    values = {k: best[k] for k in raw_space}
    best_cfg = best_config(dict(config, data=cfg["data"]), values, f"{cfg['name']}-tuned")
    resolve_config(best_cfg, str(tune_dir / "best.yaml"), cfg["name"])  # grasptk train will accept it
    header = (f"# best of {len(rows)} trial(s) of grasptk tune ({search} search, ASHA), trial {best['trial']}: "
              f"{metric} {best[metric]:.4f} on the val images of\n# {cfg['data']} (Ultralytics validation, "
              f"not the Cornell metric). Train it: grasptk train {tune_dir / 'best.yaml'}\n")
    best_yaml = atomic_write_text(tune_dir / "best.yaml", header + yaml.safe_dump(_native(best_cfg), sort_keys=False))
    summary = {"metric": metric, "split": "val", "best_trial": best["trial"], "best_score": best[metric],
               "best_values": _native(values), "n_trials": len(rows), "n_scored": len(scored),
               "samples": int(samples), "search": search, "grace_period": int(grace_period),
               "epochs": int(cfg["epochs"]), "space": raw_space, "elapsed_s": elapsed,
               "ray": address or f"local ({cpus} CPUs)", "toolkit_version": __version__}
    atomic_write_json(tune_dir / "summary.json", json.loads(json.dumps(_native(summary), default=str)))
    return TuneResult(tune_dir, best_yaml, summary)
