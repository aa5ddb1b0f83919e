"""The planner protocol and the per-scene result every planner returns."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar, Protocol

from toolkit.geometry import Grasp2D


@dataclass(frozen=True)
class PlanResult:
    """What a planner returns for one scene.

    Attributes:
        grasps: ranked best first (may be empty).
        extras: one dict per grasp with planner-specific fields (branch, contacts, pose, hand
            parameters ...), JSON-serialisable; written beside each grasp in predictions.jsonl.
        reason: why ``grasps`` is empty (or a warning), else None.
        timing_ms: per-stage wall time, e.g. ``{"segmentation": 3.1, "planning": 0.8}``.
        info: scene-level JSON-serialisable facts (mask source, shape match ...).
    """

    grasps: list[Grasp2D]
    extras: list[dict[str, Any]] = field(default_factory=list)
    reason: str | None = None
    timing_ms: dict[str, float] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)

    def to_record(self, image_id: str, top_k: int | None = None) -> dict[str, Any]:
        """The predictions-file line for this scene (DESIGN.md format plus extras)."""
        n = len(self.grasps) if top_k is None else min(top_k, len(self.grasps))
        grasps = []
        for i in range(n):
            d = self.grasps[i].to_dict()
            if i < len(self.extras):
                d.update(self.extras[i])
            grasps.append(d)
        rec: dict[str, Any] = {"image": image_id, "grasps": grasps}
        if self.reason:
            rec["reason"] = self.reason
        if self.timing_ms:
            rec["timing_ms"] = self.timing_ms
        if self.info:
            rec["info"] = self.info
        return rec


class Planner(Protocol):
    name: ClassVar[str]

    def plan_scene(self, scene, config) -> PlanResult: ...
