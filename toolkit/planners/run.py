"""Running a registered planner over the scenes of a Cornell-layout root.

One function, :func:`plan_scenes`, used by ``grasptk plan``, ``grasptk eval --planner`` and the
demo: it builds the planner's config (defaults < YAML < overrides), runs ``plan_scene`` on each
scene on the chosen executor (:mod:`toolkit.executor`: in this process, a local pool, or Ray; with
a progress bar) and never lets one scene stop the run: a scene that raises gets an empty grasp list
and the error as its ``reason``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from toolkit import planners as registry
from toolkit.config import build, packaged_config_dir
from toolkit.errors import InputFileError, UserError, first_line
from toolkit.executor import describe_exception, worker_cache
from toolkit.planners.base import PlanResult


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
    """One indexed dataset per root and worker process (indexing a root lists its folders once)."""
    from toolkit.data import open_dataset

    return worker_cache(("dataset", root), lambda: open_dataset(root))


def _planner_instance(name: str):
    """One planner instance (and so one loaded model) per name and worker process."""
    return worker_cache(("planner", name), lambda: registry.get_planner(name)())


def _plan_one(name: str, config, root: str, image_id: str) -> tuple[str, PlanResult]:
    planner = _planner_instance(name)
    t0 = time.perf_counter()
    try:
        result = planner.plan_scene(_dataset(root).scene(image_id), config)
    except Exception as exc:  # one bad scene must not stop a batch
        result = PlanResult([], reason=describe_exception(exc))
    timing = dict(result.timing_ms)
    timing.setdefault("total", (time.perf_counter() - t0) * 1000.0)
    return image_id, PlanResult(result.grasps, result.extras, unplanned_reason(result), timing, result.info)


def unplanned_reason(result: PlanResult) -> str | None:
    """The reason a scene got no grasp, with the input error behind it when segmentation failed
    on a file (``info["segmentation_error"]``, e.g. an undecodable depth image): the planner's
    fallback is what failed last, the file is what to fix."""
    err = (result.info or {}).get("segmentation_error")
    if result.grasps or not err or not result.reason or err in result.reason:
        return result.reason
    return f"{result.reason} (segmentation: {err})"


def _plan_item(shared: tuple, image_id: str) -> tuple[str, PlanResult]:
    """Executor task: ``shared = (planner name, config, root)``."""
    name, config, root = shared
    return _plan_one(name, config, root, image_id)


def _not_planned(image_id: str, reason: str) -> tuple[str, PlanResult]:
    """A scene whose task raised outside the planner or whose worker died too often."""
    return image_id, PlanResult([], reason=reason)


def model_paths(config) -> list[str]:
    """The model files a planner config names: ``source`` ``model:PATH`` and ``detector``
    (``PATH`` or ``detector:PATH``)."""
    from toolkit.planners import common

    paths = []
    source = getattr(config, "source", None)
    if isinstance(source, str) and (p := common.parse_model_source(source, ("model",))):
        paths.append(p)
    detector = getattr(config, "detector", None)
    if isinstance(detector, str) and detector:
        paths.append(common.parse_model_source(detector, ("detector",)) or detector)
    return paths


def check_models(config) -> None:
    """Load every model the config names (:func:`model_paths`, cached for the run) before any
    scene is planned, so that a missing or corrupt model file is one error naming it, not a
    failure in every scene.

    Raises:
        UserError: a model that cannot be loaded (the file and what is wrong).
    """
    from toolkit.planners import common

    for path in model_paths(config):
        try:
            common.load_predictor(path)
        except UserError:
            raise
        except Exception as exc:  # noqa: BLE001 - model loaders raise many kinds for bad files
            raise InputFileError(path, f"cannot load the model: {first_line(exc)}") from None


def plan_scenes(name: str, root: str | Path, image_ids: Sequence[str], config, workers: int = 1,
                progress: bool = True, desc: str | None = None, executor=None,
                stats=None, on_result: Callable[[str, PlanResult], None] | None = None) -> dict[str, PlanResult]:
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
            builds the planner (and loads its model) once, on its first scene. The models are
            loaded here first too (:func:`check_models`), once, to fail before any scene.
        stats: a :class:`toolkit.executor.ExecutorStats` to fill (what ran where, what loaded).
        on_result: called with ``(image_id, result)`` for each scene as soon as it is planned, in
            ``image_ids`` order (``plan`` journals each scene so that a killed run resumes).

    Returns:
        image id -> PlanResult, in ``image_ids`` order.

    Raises:
        UserError: a model file the config names cannot be loaded.
    """
    from toolkit.executor import ExecutorSpec, map_ordered

    check_models(config)
    ids = list(image_ids)
    spec = executor or ExecutorSpec("local", max(1, int(workers)))
    if spec.kind == "local" and len(ids) < 4:  # a pool's start costs more than it saves
        spec = ExecutorSpec("local", 1)
    results = map_ordered(_plan_item, ids, shared=(name, config, str(root)), spec=spec,
                          on_error=_not_planned, progress=progress, desc=desc or f"plan {name}",
                          unit="scene", leave=False, stats=stats)
    out: dict[str, PlanResult] = {}
    for image_id, result in results:
        out[image_id] = result
        if on_result is not None:
            on_result(image_id, result)
    return out
