"""Every numeric config option declares its range (``toolkit.config.num``), the defaults lie inside
it, and a value outside it is a one-line error naming the key, checked when the config is built
(before OpenCV, Open3D or numpy see it)."""

from __future__ import annotations

import dataclasses
import importlib
import math
import typing

import pytest

from toolkit.cli import main
from toolkit.config import INT_MAX, PAIR_KEY, RANGE_KEY, from_dict, to_dict
from toolkit.errors import UserError


def _roots() -> list[type]:
    """The dataclasses commands build configs from (every nested config is reached from them)."""
    from toolkit.commands.demo import DemoOptions
    from toolkit.commands.eval import EvalOptions
    from toolkit.commands.export import ExportOptions
    from toolkit.commands.predict import PredictOptions
    from toolkit.commands.split import SplitConfig
    from toolkit.commands.synth import SynthRun
    from toolkit.labels.dataset import ConvertConfig
    from toolkit.models.grasp_network.config import GraspNetworkConfig
    from toolkit.planners import PLANNERS

    planners = []
    for spec in PLANNERS.values():
        module, cls = spec.split(":")
        planners.append(getattr(importlib.import_module(module), cls).Config)
    return planners + [SplitConfig, ExportOptions, DemoOptions, PredictOptions, EvalOptions, SynthRun,
                       ConvertConfig, GraspNetworkConfig]


def _types(tp) -> list:
    return [tp] + [t for a in typing.get_args(tp) for t in _types(a)]


def _config_classes() -> list[type]:
    seen: list[type] = []

    def walk(cls):
        if cls in seen:
            return
        seen.append(cls)
        for tp in typing.get_type_hints(cls).values():
            for t in _types(tp):
                if isinstance(t, type) and dataclasses.is_dataclass(t):
                    walk(t)

    for root in _roots():
        walk(root)
    return seen


def _numeric_fields() -> list[tuple[type, dataclasses.Field, type]]:
    out = []
    for cls in _config_classes():
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            kinds = [t for t in _types(hints[f.name]) if t in (int, float)]
            if kinds:
                out.append((cls, f, float if float in kinds else int))
    return out


FIELDS = _numeric_fields()


def _id(item) -> str:
    cls, f, _ = item
    return f"{cls.__name__}.{f.name}"


def test_the_walk_reaches_every_config_family():
    names = {c.__name__ for c in _config_classes()}
    for expected in ("FeaturesConfig", "SBConvNetConfig", "PrimitivesConfig", "CuttingPlaneConfig",
                     "GRConvNetConfig", "CloudSegmentConfig", "GripperLimits", "SegmentConfig", "EdgeConfig",
                     "CameraConfig", "NoiseConfig", "GraspNetworkConfig", "AugmentConfig", "EvalOptions"):
        assert expected in names
    assert len(FIELDS) > 250


@pytest.mark.parametrize("item", FIELDS, ids=_id)
def test_every_numeric_field_declares_a_range_holding_its_default(item):
    cls, f, kind = item
    bounds = f.metadata.get(RANGE_KEY)
    assert bounds is not None, f"{cls.__name__}.{f.name} has no declared range (use toolkit.config.num)"
    lo, hi = bounds
    assert lo is None or hi is None or lo <= hi
    default = cls().__getattribute__(f.name)
    values = default if isinstance(default, (list, tuple)) else [default]
    for v in values:
        if v is None:
            continue
        assert (lo is None or v >= lo) and (hi is None or v <= hi), f"{cls.__name__}.{f.name}={v} outside {bounds}"


@pytest.mark.parametrize("item", FIELDS, ids=_id)
def test_a_value_past_either_bound_is_refused_naming_the_key(item):
    cls, f, kind = item
    lo, hi = f.metadata[RANGE_KEY]
    default = getattr(cls(), f.name)
    is_list = isinstance(default, (list, tuple)) or typing.get_origin(typing.get_type_hints(cls)[f.name]) in (list, tuple)
    beyond = []
    if hi is not None and hi < (INT_MAX if kind is int else math.inf):
        beyond.append(hi + 1 if kind is int else hi * 1.5 + 1)
    if lo is not None:
        beyond.append(lo - 1 if kind is int else lo - abs(lo) * 0.5 - 1)
    assert beyond, f"{cls.__name__}.{f.name}: no finite bound"
    for v in beyond:
        value = [v, v] if is_list else v
        with pytest.raises(UserError, match=rf"cfg\.{f.name}(\[\d\])?: .* outside its range"):
            from_dict(cls, {f.name: value}, where="cfg")


def test_defaults_build_through_from_dict():
    """The defaults, written out and read back, pass every check (ranges and pairs)."""
    for cls in _config_classes():
        assert from_dict(cls, to_dict(cls())) == cls()


def test_pairs_need_low_before_high():
    from toolkit.synth.config import CameraConfig

    pairs = [f.name for f in dataclasses.fields(CameraConfig) if f.metadata.get(PAIR_KEY)]
    assert "focal_px" in pairs
    with pytest.raises(UserError, match=r"cfg\.focal_px: expected \[low, high\] with low <= high"):
        from_dict(CameraConfig, {"focal_px": [600.0, 570.0]}, where="cfg")
    with pytest.raises(UserError, match=r"cfg\.focal_px: expected \[low, high\]"):
        from_dict(CameraConfig, {"focal_px": [600.0]}, where="cfg")


@pytest.mark.parametrize("argv, key", [
    (["plan", "--planner", "sbconvnet", "--set", "grabcut_iters=1000000"], "grabcut_iters"),
    (["convert", "edges", "--set", "segment.close_px=100000"], "close_px"),
    (["plan", "--planner", "primitives", "--set", "fit.seed=-3"], "seed"),
    (["synth", "--set", "camera.width_px=0"], "width_px"),
    (["eval", "--predictions", "p.jsonl", "--set", "crop_size_px=0"], "crop_size_px"),
])
def test_cli_names_the_key_and_exits_2(argv, key, tmp_path, capsys):
    """Out-of-range ``--set`` values stop the command before any work, with the key in one line."""
    extra = ["--out", str(tmp_path / "out")]
    if argv[0] in ("plan", "eval", "convert"):
        extra += ["--data", str(tmp_path / "nowhere")]
    rc = main(argv + extra)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and key in err[0] and "range" in err[0], err
