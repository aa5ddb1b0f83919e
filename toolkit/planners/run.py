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

from toolkit.config import apply_overrides, from_dict, load_yaml
from toolkit.planners import get_planner
from toolkit.planners.base import PlanResult

# per-process caches: one planner instance per name, one indexed dataset per root
_INSTANCES: dict[str, Any] = {}
_DATASETS: dict[str, Any] = {}


def planner_config(name: str, config_file: str | None = None, overrides: Sequence[str] | None = None,
                   values: dict[str, Any] | None = None):
    """The planner's ``Config`` dataclass: defaults < ``config_file`` < ``values`` < ``overrides``."""
    cls = get_planner(name)
    data = load_yaml(config_file) if config_file else {}
    data.update({k: v for k, v in (values or {}).items() if v is not None})
    data = apply_overrides(data, list(overrides or []))
    return from_dict(cls.Config, data, where=config_file or f"{name} options")


def _dataset(root: str):
    """One indexed dataset per root and process (indexing a root lists its folders once)."""
    from toolkit.cornell import CornellDataset

    if root not in _DATASETS:
        _DATASETS[root] = CornellDataset(root)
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
        _INSTANCES[name] = get_planner(name)()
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
