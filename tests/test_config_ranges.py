"""Every numeric config option declares its range (``toolkit.config.num``), the defaults lie inside
it, and a value outside it is a one-line error naming the key, checked when the config is built
(before OpenCV, Open3D or numpy see it)."""

from __future__ import annotations

import dataclasses
import math
import typing

import pytest
from helpers_configs import config_classes, numeric_fields

from toolkit.cli import main
from toolkit.config import INT_MAX, PAIR_KEY, RANGE_KEY, from_dict, to_dict
from toolkit.errors import UserError

FIELDS = numeric_fields()


def _id(item) -> str:
    cls, f, _ = item
    return f"{cls.__name__}.{f.name}"


def test_the_walk_reaches_every_config_family():
    names = {c.__name__ for c in config_classes()}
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
        with pytest.raises(UserError, match=rf"cfg: {f.name}(\[\d\])?: .* outside its range"):
            from_dict(cls, {f.name: value}, where="cfg")


def test_defaults_build_through_from_dict():
    """The defaults, written out and read back, pass every check (ranges and pairs)."""
    for cls in config_classes():
        assert from_dict(cls, to_dict(cls())) == cls()


def test_pairs_need_low_before_high():
    from toolkit.synth.config import CameraConfig

    pairs = [f.name for f in dataclasses.fields(CameraConfig) if f.metadata.get(PAIR_KEY)]
    assert "focal_px" in pairs
    with pytest.raises(UserError, match=r"cfg: focal_px: expected \[low, high\] with low <= high"):
        from_dict(CameraConfig, {"focal_px": [600.0, 570.0]}, where="cfg")
    with pytest.raises(UserError, match=r"cfg: focal_px: expected 2 numbers"):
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
