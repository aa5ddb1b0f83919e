"""Grasp planners behind one protocol and a registry.

A planner is a class with ``name``, a config dataclass ``Config`` and
``plan_scene(scene, config) -> PlanResult`` (2D/3D planners on a Cornell-layout scene). Point-cloud
planners also implement ``plan_cloud(points_xyz_m, config) -> dict`` (the ``--cloud`` JSON).
Modules are imported lazily through :func:`get_planner`; an unknown name lists the valid ones.
"""

from __future__ import annotations

import importlib

from toolkit.errors import UserError
from toolkit.planners.base import Planner, PlanResult

__all__ = ["PLANNERS", "PlanResult", "Planner", "get_planner"]

# planner name -> "module:Class"
PLANNERS: dict[str, str] = {
    "features": "toolkit.planners.features:FeaturesPlanner",
    "sbconvnet": "toolkit.planners.sbconvnet:SBConvNetPlanner",
    "primitives": "toolkit.planners.primitives:PrimitivesPlanner",
    "cutting_plane": "toolkit.planners.cutting_plane:CuttingPlanePlanner",
    "grconvnet": "toolkit.planners.grconvnet:GRConvNetPlanner",
}


def get_planner(name: str) -> type:
    """The planner class registered under ``name``."""
    if name not in PLANNERS:
        raise UserError(f"unknown planner {name!r}; valid: {', '.join(PLANNERS)}")
    module_name, cls_name = PLANNERS[name].split(":")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name == module_name:
            raise UserError(f"planner {name!r} is not implemented yet") from None
        raise
    return getattr(module, cls_name)
