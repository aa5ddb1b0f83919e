"""One config path: shipped configs equal the dataclass defaults, ``plan`` and ``eval --planner``
resolve planner configs the same way, ``--config`` is honoured (a missing file is exit 2)
everywhere, and an installed wheel finds its configs from any folder."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from toolkit.cli import main
from toolkit.config import (
    build,
    from_dict,
    load_yaml,
    packaged_config,
    packaged_config_names,
    to_dict,
)
from toolkit.errors import UserError

REPO = Path(__file__).resolve().parents[1]


def _config_class(name: str):
    """The dataclass a shipped config fills (None for training configs, checked separately)."""
    if name.startswith("plan/"):
        from toolkit.planners import get_planner

        return get_planner(name.split("/", 1)[1]).Config
    if name.startswith("convert/"):
        from toolkit.labels.dataset import ConvertConfig

        return ConvertConfig
    if name == "synth":
        from toolkit.synth.config import SynthConfig

        return SynthConfig
    if name == "eval":
        from toolkit.commands.eval import EvalOptions

        return EvalOptions
    return None


@pytest.mark.parametrize("name", [n for n in packaged_config_names() if _config_class(n)])
def test_every_shipped_config_equals_the_dataclass_defaults(name):
    cls = _config_class(name)
    shipped, default = from_dict(cls, load_yaml(packaged_config(name))), cls()

    def effective(cfg) -> dict:
        d = to_dict(cfg)
        if hasattr(cfg, "category_table"):  # synth: {} means the built-in category table
            d["objects"]["categories"] = cfg.category_table()
        return d

    assert effective(shipped) == effective(default)


def test_every_planner_ships_a_config_and_the_other_shipped_files_load():
    from toolkit.labels.objects import load_class_map
    from toolkit.planners import PLANNERS

    names = packaged_config_names()
    assert {f"plan/{p}" for p in PLANNERS} <= set(names)
    assert {"train/edges-obb", "train/grasps-obb", "train/household-detect", "train/grasp-network"} <= set(names)
    assert load_class_map(None).classes  # household.yaml, the default class map
    for n in names:
        if n.startswith("train/"):
            assert load_yaml(packaged_config(n))["task"]


def test_checkout_configs_folder_is_the_packaged_one():
    assert (REPO / "configs" / "plan" / "features.yaml").resolve() == Path(str(packaged_config("plan/features"))).resolve()


def test_build_precedence_and_sources(tmp_path):
    from toolkit.planners.features import FeaturesConfig

    assert build(FeaturesConfig, default="plan/features") == FeaturesConfig()
    f = tmp_path / "f.yaml"
    f.write_text("jaw_px: 12\n")
    assert build(FeaturesConfig, default="plan/features", config_file=f).jaw_px == 12
    got = build(FeaturesConfig, default="plan/features", config_file=f, values={"jaw_px": 14},
                overrides=["jaw_px=16"])
    assert got.jaw_px == 16
    sections = tmp_path / "s.yaml"
    sections.write_text("features: {jaw_px: 9}\nsbconvnet: {}\n")
    assert build(FeaturesConfig, config_file=sections, section="features").jaw_px == 9
    with pytest.raises(UserError, match="--set"):
        build(FeaturesConfig, default="plan/features", overrides=["jaw_px=abc"])
    with pytest.raises(UserError, match="not found"):
        build(FeaturesConfig, config_file=tmp_path / "missing.yaml")
    with pytest.raises(UserError, match="folder"):
        build(FeaturesConfig, config_file=tmp_path)
    with pytest.raises(UserError, match="no shipped config"):
        packaged_config("plan/nope")


def test_overrides_for_one_planner_among_several():
    from toolkit.planners.run import overrides_for

    items = ["features.jaw_px=3", "seed=1", "sbconvnet.hand=parallel"]
    assert overrides_for("features", ["features", "sbconvnet"], items) == ["jaw_px=3", "seed=1"]
    assert overrides_for("sbconvnet", ["features", "sbconvnet"], items) == ["seed=1", "hand=parallel"]


# --- every command that takes --config: a missing file is exit 2 --------------------------------

def _commands_with_config(root: str, tmp: Path) -> list[list[str]]:
    out = str(tmp / "o")
    return [
        ["plan", "--planner", "features", "--cornell", root, "--out", f"{out}.jsonl"],
        ["eval", "--planner", "features", "--cornell", root, "--out", out],
        ["eval", "--predictions", f"{out}.jsonl", "--cornell", root, "--out", out],
        ["convert", "edges", "--cornell", root, "--out", out],
        ["synth", "--out", out, "--scenes", "1"],
        ["split", root, "--out", f"{out}.json"],
        ["predict", "m.onnx", "--images", root, "--out", f"{out}.json"],
        ["export", out],
        ["demo", "--quick", "--out", out],
        ["train"],
    ]


def test_missing_config_file_is_exit_2_on_every_command(synth_root, tmp_path, capsys):
    missing = str(tmp_path / "nonexistent.yaml")
    for argv in _commands_with_config(str(synth_root), tmp_path):
        rc = main([*argv, "--config", missing])
        err = capsys.readouterr().err
        assert rc == 2, argv
        assert "nonexistent.yaml" in err and "not found" in err, (argv, err)
        assert not (tmp_path / "o").exists(), argv


# --- plan and eval --planner: the same config, the same predictions -----------------------------

@pytest.mark.parametrize("planner", ["features", "sbconvnet", pytest.param("primitives", marks=pytest.mark.xfail(
    reason="primitives is not deterministic yet (issue 16)", strict=False)), "cutting_plane"])
def test_plan_and_eval_planner_give_identical_predictions(planner, synth_root, tmp_path):
    from toolkit.cornell import CornellDataset
    from toolkit.cornell.splits import make_object_split, save_split

    split = make_object_split(CornellDataset(synth_root), folds=6, seed=0)  # 4 test scenes
    split_file = tmp_path / "split.json"
    save_split(split, split_file)
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text(f"{planner}: {{}}\n")  # sections form: shipped defaults for the planner
    plan_out = tmp_path / "plan.jsonl"
    assert main(["plan", "--planner", planner, "--cornell", str(synth_root), "--split", str(split_file),
                 "--fold", "0", "--config", str(cfg), "--out", str(plan_out)]) == 0
    assert main(["eval", "--planner", planner, "--cornell", str(synth_root), "--split", str(split_file),
                 "--folds", "0", "--no-progress", "--config", str(cfg), "--out", str(tmp_path / "ev")]) == 0
    evaluated = next((tmp_path / "ev" / "predictions").glob("*/fold0.jsonl"))

    def grasps(path):
        return {r["image"]: [{k: g[k] for k in ("x", "y", "angle_rad", "width", "height", "score")}
                             for g in r["grasps"]]
                for r in map(json.loads, Path(path).read_text().splitlines())}

    assert grasps(plan_out) == grasps(evaluated)
    saved = json.loads((tmp_path / "plan.config.json").read_text())["config"]
    cls = __import__("toolkit.planners", fromlist=["get_planner"]).get_planner(planner).Config
    assert saved == to_dict(cls())  # the shipped default equals the dataclass default


def test_eval_planner_honours_config_and_rejects_flat_files_for_several(synth_root, tmp_path, capsys):
    flat = tmp_path / "flat.yaml"
    flat.write_text("jaw_px: 11\n")
    out = tmp_path / "ev"
    assert main(["eval", "--planner", "features,sbconvnet", "--cornell", str(synth_root), "--folds", "0",
                 "--config", str(flat), "--out", str(out)]) == 2
    assert "one section per planner" in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    bad.write_text("features: {jaw_px: not-a-number}\n")
    assert main(["eval", "--planner", "features", "--cornell", str(synth_root), "--folds", "0",
                 "--config", str(bad), "--out", str(out)]) == 2
    assert "jaw_px" in capsys.readouterr().err


# --- the installed wheel ----------------------------------------------------------------------

@pytest.mark.slow
def test_wheel_plans_and_evaluates_with_packaged_configs_from_another_folder(synth_root, tmp_path):
    """Build a wheel, install it (no deps) into a fresh venv whose dependencies come from this
    one through a .pth line, and run plan + eval from a folder that is not the checkout."""
    import site  # noqa: F401
    import sysconfig

    dist = tmp_path / "dist"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation",
                    "-w", str(dist), str(REPO)], check=True, capture_output=True, timeout=300)
    wheel = next(dist.glob("grasptk-*.whl"))
    import zipfile

    names = zipfile.ZipFile(wheel).namelist()
    assert "toolkit/configs/plan/features.yaml" in names and "toolkit/configs/household.yaml" in names
    venv = tmp_path / "fresh"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    py = venv / "bin" / "python"
    fresh_site = Path(subprocess.check_output([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                                              text=True).strip())
    (fresh_site / "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(fresh_site),
                    str(wheel)], check=True, capture_output=True, timeout=300)
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    where = subprocess.check_output([str(py), "-c", "import toolkit; print(toolkit.__file__)"], cwd=work,
                                    env=env, text=True).strip()
    assert where.startswith(str(fresh_site)), where
    run = [str(py), "-m", "toolkit"]
    for planner in ("features", "primitives"):
        p = subprocess.run([*run, "plan", "--planner", planner, "--cornell", str(synth_root), "--limit", "2",
                            "--out", f"{planner}.jsonl"], cwd=work, env=env, capture_output=True, text=True,
                           timeout=300)
        assert p.returncode == 0, p.stderr
        saved = json.loads((work / f"{planner}.config.json").read_text())
        assert saved["config"]["source" if planner == "features" else "scene_pick"]
    p = subprocess.run([*run, "eval", "--predictions", "features.jsonl", "--cornell", str(synth_root),
                        "--out", "ev"], cwd=work, env=env, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert (work / "ev" / "metrics.json").is_file()
    p = subprocess.run([*run, "convert", "objects", "--cornell", str(synth_root), "--out", "objs",
                        "--no-progress"], cwd=work, env=env, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
