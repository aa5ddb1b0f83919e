"""The config dataclasses the commands build, walked from their roots (for the range tests and
the config fuzz family)."""

from __future__ import annotations

import dataclasses
import importlib
import typing


def config_roots() -> dict[str, type]:
    """Command -> the dataclass it builds its config from (every nested config is reached from them)."""
    from toolkit.commands.demo import DemoOptions
    from toolkit.commands.eval import EvalOptions
    from toolkit.commands.export import ExportOptions
    from toolkit.commands.predict import PredictOptions
    from toolkit.commands.split import SplitConfig
    from toolkit.commands.synth import SynthRun
    from toolkit.labels.dataset import ConvertConfig
    from toolkit.models.grasp_network.config import GraspNetworkConfig
    from toolkit.planners import PLANNERS

    roots = {}
    for name, spec in PLANNERS.items():
        module, cls = spec.split(":")
        roots[f"plan/{name}"] = getattr(importlib.import_module(module), cls).Config
    roots.update({"split": SplitConfig, "export": ExportOptions, "demo": DemoOptions, "predict": PredictOptions,
                  "eval": EvalOptions, "synth": SynthRun, "convert": ConvertConfig,
                  "train/grasp-network": GraspNetworkConfig})
    return roots


def _types(tp) -> list:
    return [tp] + [t for a in typing.get_args(tp) for t in _types(a)]


def _nested(tp) -> type | None:
    for t in _types(tp):
        if isinstance(t, type) and dataclasses.is_dataclass(t):
            return t
    return None


def numeric_keys(root: type, prefix: str = "") -> list[tuple[str, type, dataclasses.Field, type]]:
    """``(dotted key, owning class, field, int|float)`` for every numeric field reachable from ``root``."""
    out = []
    hints = typing.get_type_hints(root)
    for f in dataclasses.fields(root):
        tp = hints[f.name]
        inner = _nested(tp)
        if inner is not None and inner is not root:
            out += numeric_keys(inner, f"{prefix}{f.name}.")
            continue
        kinds = [t for t in _types(tp) if t in (int, float)]
        if kinds:
            out.append((f"{prefix}{f.name}", root, f, float if float in kinds else int))
    return out


def config_classes() -> list[type]:
    """Every config dataclass reachable from the roots, each once."""
    seen: list[type] = []

    def walk(cls):
        if cls in seen:
            return
        seen.append(cls)
        for tp in typing.get_type_hints(cls).values():
            inner = _nested(tp)
            if inner is not None:
                walk(inner)

    for root in config_roots().values():
        walk(root)
    return seen


def numeric_fields() -> list[tuple[type, dataclasses.Field, type]]:
    """``(class, field, int|float)`` for every numeric field of every config class, each once."""
    out = []
    for cls in config_classes():
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            kinds = [t for t in _types(hints[f.name]) if t in (int, float)]
            if kinds:
                out.append((cls, f, float if float in kinds else int))
    return out
