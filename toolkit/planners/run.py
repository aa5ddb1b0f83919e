"""Running a registered planner over the scenes of a Cornell-layout root.

One function, :func:`plan_scenes`, used by ``grasptk plan``, ``grasptk eval --planner`` and the
demo: it builds the planner's config (defaults < YAML < overrides), runs ``plan_scene`` on each
scene on the chosen executor (:mod:`toolkit.executor`: in this process, a local pool, or Ray; with
a progress bar) and never lets one scene stop the run: a scene that raises gets an empty grasp list
and the error as its ``reason``.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from toolkit.config import apply_overrides, from_dict, load_yaml
from toolkit.executor import describe_exception, worker_cache
from toolkit.planners import get_planner
from toolkit.planners.base import PlanResult


def planner_config(name: str, config_file: str | None = None, overrides: Sequence[str] | None = None,
                   values: dict[str, Any] | None = None):
    """The planner's ``Config`` dataclass: defaults < ``config_file`` < ``values`` < ``overrides``."""
    cls = get_planner(name)
    data = load_yaml(config_file) if config_file else {}
    data.update({k: v for k, v in (values or {}).items() if v is not None})
    data = apply_overrides(data, list(overrides or []))
    return from_dict(cls.Config, data, where=config_file or f"{name} options")


def _dataset(root: str):
    """One indexed dataset per root and worker process (indexing a root lists its folders once)."""
    from toolkit.cornell import CornellDataset

    return worker_cache(("dataset", root), lambda: CornellDataset(root))


def _planner_instance(name: str):
    """One planner instance (and so one loaded model) per name and worker process."""
    return worker_cache(("planner", name), lambda: get_planner(name)())


def _plan_one(name: str, config, root: str, image_id: str) -> tuple[str, PlanResult]:
    planner = _planner_instance(name)
    t0 = time.perf_counter()
    try:
        result = planner.plan_scene(_dataset(root).scene(image_id), config)
    except Exception as exc:  # one bad scene must not stop a batch
        result = PlanResult([], reason=describe_exception(exc))
    timing = dict(result.timing_ms)
    timing.setdefault("total", (time.perf_counter() - t0) * 1000.0)
    return image_id, PlanResult(result.grasps, result.extras, result.reason, timing, result.info)


def _plan_item(shared: tuple, image_id: str) -> tuple[str, PlanResult]:
    """Executor task: ``shared = (planner name, config, root)``."""
    name, config, root = shared
    return _plan_one(name, config, root, image_id)


def _not_planned(image_id: str, reason: str) -> tuple[str, PlanResult]:
    """A scene whose task raised outside the planner or whose worker died too often."""
    return image_id, PlanResult([], reason=reason)


def plan_scenes(name: str, root: str | Path, image_ids: Sequence[str], config, workers: int = 1,
                progress: bool = True, desc: str | None = None, executor=None,
                stats=None) -> dict[str, PlanResult]:
    """Plan every scene in ``image_ids`` with planner ``name``.

    Args:
        name: registered planner name.
        root: Cornell-layout root (each worker opens it itself; scenes are read lazily).
        image_ids: scenes to plan, in output order.
        config: the planner's Config instance (see :func:`planner_config`).
        workers: processes (1 = in this process); ignored when ``executor`` is given.
        progress: show a tqdm bar on stderr.
        desc: the bar's label.
        executor: a :class:`toolkit.executor.ExecutorSpec` (local pool or Ray); each worker
            builds the planner (and loads its model) once, on its first scene.
        stats: a :class:`toolkit.executor.ExecutorStats` to fill (what ran where, what loaded).

    Returns:
        image id -> PlanResult, in ``image_ids`` order.
    """
    from toolkit.executor import ExecutorSpec, map_ordered

    ids = list(image_ids)
    spec = executor or ExecutorSpec("local", max(1, int(workers)))
    if spec.kind == "local" and len(ids) < 4:  # a pool's start costs more than it saves
        spec = ExecutorSpec("local", 1)
    results = map_ordered(_plan_item, ids, shared=(name, config, str(root)), spec=spec,
                          on_error=_not_planned, progress=progress, desc=desc or f"plan {name}",
                          unit="scene", leave=False, stats=stats)
    return dict(results)
