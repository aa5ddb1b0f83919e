"""Running a registered planner over the scenes of a Cornell-layout root.

One function, :func:`plan_scenes`, used by ``grasptk plan``, ``grasptk eval --planner`` and the
demo: it builds the planner's config (defaults < YAML < overrides), runs ``plan_scene`` on each
scene (optionally in a process pool, with a progress bar) and never lets one scene stop the run: a
scene that raises gets an empty grasp list and the error as its ``reason``.
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from toolkit import planners as registry
from toolkit.config import build, packaged_config_dir
from toolkit.planners.base import PlanResult

# per-process caches: one planner instance per name, one indexed dataset per root
_INSTANCES: dict[str, Any] = {}
_DATASETS: dict[str, Any] = {}


def shipped_planner_config(name: str) -> str | None:
    """The shipped config name of planner ``name`` (``"plan/features"``), or None if none ships."""
    return f"plan/{name}" if (packaged_config_dir() / "plan" / f"{name}.yaml").is_file() else None


def planner_config(name: str, config_file: str | None = None, overrides: Sequence[str] | None = None,
                   values: dict[str, Any] | None = None, sections_only: bool = False):
    """The planner's ``Config``, the one resolution shared by ``plan``, ``eval --planner`` and
    the demo: defaults < the shipped ``configs/plan/<name>.yaml`` or the user's ``config_file``
    (its ``<name>:`` section when it has one; with ``sections_only`` only that section) <
    ``values`` (explicit flags such as ``--source``) < ``overrides`` (``--set``)."""
    cls = registry.get_planner(name)
    return build(cls.Config, default=shipped_planner_config(name), config_file=config_file,
                 values=values, overrides=list(overrides or []), section=name,
                 sections_only=sections_only)


def overrides_for(name: str, planners: Sequence[str], overrides: Sequence[str]) -> list[str]:
    """The ``--set`` items meant for planner ``name`` among several: ``name.key=v`` (prefix
    dropped) and unprefixed ``key=v``; items prefixed with another planner's name are left out."""
    out = []
    for item in overrides:
        head = item.split("=", 1)[0].split(".", 1)
        if head[0] == name and len(head) == 2:
            out.append(item[len(name) + 1:])
        elif head[0] not in planners:
            out.append(item)
    return out


def _dataset(root: str):
    """One indexed dataset per root and process (indexing a root lists its folders once)."""
    from toolkit.data import open_dataset

    if root not in _DATASETS:
        _DATASETS[root] = open_dataset(root)
    return _DATASETS[root]


def _plan_one(name: str, config, root: str, image_id: str) -> tuple[str, PlanResult]:
    planner = _planner_instance(name)
    t0 = time.perf_counter()
    try:
        result = planner.plan_scene(_dataset(root).scene(image_id), config)
    except Exception as exc:  # one bad scene must not stop a batch
        last = traceback.extract_tb(exc.__traceback__)[-1]
        result = PlanResult([], reason=f"{type(exc).__name__}: {exc} (at {Path(last.filename).name}:{last.lineno})")
    timing = dict(result.timing_ms)
    timing.setdefault("total", (time.perf_counter() - t0) * 1000.0)
    return image_id, PlanResult(result.grasps, result.extras, result.reason, timing, result.info)


def _planner_instance(name: str):
    if name not in _INSTANCES:
        _INSTANCES[name] = registry.get_planner(name)()
    return _INSTANCES[name]


def _plan_chunk(args):
    name, config, root, ids = args
    return [_plan_one(name, config, root, i) for i in ids]


def plan_scenes(name: str, root: str | Path, image_ids: Sequence[str], config, workers: int = 1,
                progress: bool = True, desc: str | None = None) -> dict[str, PlanResult]:
    """Plan every scene in ``image_ids`` with planner ``name``.

    Args:
        name: registered planner name.
        root: Cornell-layout root (each worker opens it itself; scenes are read lazily).
        image_ids: scenes to plan, in output order.
        config: the planner's Config instance (see :func:`planner_config`).
        workers: processes (1 = in this process).
        progress: show a tqdm bar on stderr.

    Returns:
        image id -> PlanResult, in ``image_ids`` order.
    """
    from tqdm import tqdm

    ids = list(image_ids)
    root = str(root)
    results: dict[str, PlanResult] = {}
    bar = tqdm(total=len(ids), desc=desc or f"plan {name}", unit="scene", disable=not progress, leave=False)
    if workers <= 1 or len(ids) < 4:
        for i in ids:
            k, r = _plan_one(name, config, root, i)
            results[k] = r
            bar.update(1)
    else:
        chunk = max(1, min(16, len(ids) // (workers * 4) or 1))
        jobs = [(name, config, root, ids[s:s + chunk]) for s in range(0, len(ids), chunk)]
        with ProcessPoolExecutor(max_workers=workers) as pool:
            for out in pool.map(_plan_chunk, jobs):
                for k, r in out:
                    results[k] = r
                bar.update(len(out))
    bar.close()
    return {i: results[i] for i in ids}
