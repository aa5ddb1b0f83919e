"""Generated bad inputs through the CLI entry points: every one ends in exit 2 with one line on
stderr, or exit 0 with the bad item reported; never a traceback (an exception out of ``main``).

Families: label files (cpos), predictions, split files, z.txt, images, YAML configs, ``--set``
values (the planners' options, and every numeric option of every command's config), point clouds,
own-data grasp files. Kept small (a few hundred cases in all)."""

from __future__ import annotations

import dataclasses
import json
import shutil
import string
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from toolkit.cli import main

SETTINGS = settings(max_examples=25, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

NUMBERS = st.sampled_from(["nan", "inf", "-inf", "1e308", "-1e308", "1e400", "0", "-0", "-1", "1" * 400,
                           "3.5", "0x10", "", " ", "1,2", "١٢"])
TEXT = st.text(alphabet=string.printable + "ÿ\x00\ufeff", max_size=200)


@pytest.fixture(scope="module")
def tiny_root(synth_root, tmp_path_factory) -> Path:
    """Two synthetic scenes (flat Cornell layout, no synth.json: read as real Cornell)."""
    out = tmp_path_factory.mktemp("fuzz") / "root"
    out.mkdir()
    for image_id in ("pcd0100", "pcd0101"):
        for f in (synth_root / "01").glob(f"{image_id}*"):
            if not f.name.endswith("mask.png"):
                shutil.copy(f, out / f.name)
    return out


def _run(argv: list[str], capsys) -> tuple[int, str]:
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc in (0, 2), (argv, rc, err)
    if rc == 2:
        lines = [x for x in err.strip().splitlines() if x.strip()]
        assert lines and lines[-1].startswith("grasptk "), err
        assert "Traceback" not in err
    return rc, err


def _copy_root(src: Path, dst: Path) -> Path:
    if dst.exists():
        shutil.rmtree(dst)
    shutil.copytree(src, dst)
    return dst


# --- label files ------------------------------------------------------------------------------

@SETTINGS
@given(lines=st.lists(st.tuples(NUMBERS | st.floats(allow_nan=True, allow_infinity=True).map(str),
                                NUMBERS | st.floats(allow_nan=True, allow_infinity=True).map(str)),
                      max_size=12), extra=TEXT)
def test_cpos_files(lines, extra, tiny_root, tmp_path, capsys):
    root = _copy_root(tiny_root, tmp_path / "r")
    text = "\r\n".join(f"{a} {b}" for a, b in lines) + extra
    (root / "pcd0100cpos.txt").write_text(text, encoding="utf-8", errors="surrogateescape")
    _run(["info", str(root)], capsys)
    preds = tmp_path / "p.jsonl"
    preds.write_text(json.dumps({"image": "pcd0100", "grasps": [
        {"x": 300, "y": 200, "angle_rad": 0.1, "width": 40, "height": 20, "score": 1}]}) + "\n")
    _run(["eval", "--predictions", str(preds), "--data", str(root), "--out", str(tmp_path / "e")], capsys)
    _run(["eval", "--predictions", str(preds), "--data", str(root), "--protocol", "crop", "--iou", "raster",
          "--out", str(tmp_path / "e2")], capsys)


@SETTINGS
@given(data=st.binary(max_size=300))
def test_binary_label_and_side_files(data, tiny_root, tmp_path, capsys):
    root = _copy_root(tiny_root, tmp_path / "r")
    (root / "pcd0101cneg.txt").write_bytes(data)
    (root / "z.txt").write_bytes(data)
    (root / "backgroundMapping.txt").write_bytes(data)
    _run(["info", str(root)], capsys)
    _run(["convert", "grasps", "--data", str(root), "--out", str(tmp_path / "g"), "--no-progress"], capsys)


# --- predictions and split files --------------------------------------------------------------

GRASP_FIELD = st.sampled_from(["x", "y", "angle_rad", "width", "height", "score"])
JSON_VALUE = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=5),
                          lambda c: st.lists(c, max_size=3) | st.dictionaries(st.text(max_size=3), c, max_size=3),
                          max_leaves=8)


@SETTINGS
@given(records=st.lists(st.fixed_dictionaries(
    {"image": st.sampled_from(["pcd0100", "pcd0101", "100", "pcdX", "", 7]),
     "grasps": st.lists(st.dictionaries(GRASP_FIELD, JSON_VALUE | NUMBERS, max_size=6), max_size=3)}),
    max_size=3), raw=TEXT)
def test_prediction_files(records, raw, tiny_root, tmp_path, capsys):
    preds = tmp_path / "p.jsonl"
    preds.write_text("\n".join(json.dumps(r) for r in records) + "\n" + raw, encoding="utf-8",
                     errors="surrogateescape")
    for protocol, iou in (("full", "exact"), ("crop", "raster")):
        _run(["eval", "--predictions", str(preds), "--data", str(tiny_root), "--protocol", protocol, "--iou", iou,
              "--out", str(tmp_path / f"e-{protocol}")], capsys)


@SETTINGS
@given(split=JSON_VALUE, text=TEXT)
def test_split_files(split, text, tiny_root, tmp_path, capsys):
    preds = tmp_path / "p.jsonl"
    preds.write_text(json.dumps({"image": "pcd0100", "grasps": []}) + "\n")
    for content in (json.dumps(split), text, json.dumps({"kind": "image", "folds": split})):
        f = tmp_path / "split.json"
        f.write_text(content, encoding="utf-8", errors="surrogateescape")
        _run(["eval", "--predictions", str(preds), "--data", str(tiny_root), "--split", str(f),
              "--out", str(tmp_path / "e")], capsys)


# --- configs ----------------------------------------------------------------------------------

YAML_TEXT = st.one_of(TEXT, st.sampled_from([
    "a: [", "- 1\n- 2", "!!python/object:os.system 'true'", "{1: 2}", "null", "[" * 3000, "a: " + "9" * 5000,
    "jaw_px: .nan", "jaw_px: -1e999", "seed: -5", "margin_px: [1, 2]", "source: 7", "? [a]\n: 1",
    "\xff\xfe bad", "segment: {min_area_px: 1e12}"]))


@SETTINGS
@given(text=YAML_TEXT)
def test_yaml_configs(text, tiny_root, tmp_path, capsys):
    cfg = tmp_path / "c.yaml"
    cfg.write_bytes(text.encode("utf-8", errors="surrogateescape"))
    _run(["plan", "--planner", "features", "--data", str(tiny_root), "--limit", "1", "--config", str(cfg),
          "--out", str(tmp_path / "p.jsonl")], capsys)
    _run(["eval", "--predictions", str(tmp_path / "missing.jsonl"), "--data", str(tiny_root), "--config", str(cfg),
          "--out", str(tmp_path / "e")], capsys)
    _run(["split", str(tiny_root), "--config", str(cfg), "--out", str(tmp_path / "s.json")], capsys)


SET_KEYS = {"features": ["jaw_px", "margin_px", "angle_step_deg", "angle_max_deg", "max_grasps", "focal_px",
                         "rotation_step_deg", "area_ratio_ok", "source", "conf"],
            "sbconvnet": ["jaw_px", "hand", "pivot_step_deg", "margin_px", "source", "camera_distance_mm"]}


@SETTINGS
@given(planner=st.sampled_from(sorted(SET_KEYS)), data=st.data(), value=NUMBERS | TEXT.map(lambda t: t[:12]))
def test_set_values(planner, data, value, tiny_root, tmp_path, capsys):
    key = data.draw(st.sampled_from(SET_KEYS[planner]))
    rc, err = _run(["plan", "--planner", planner, "--data", str(tiny_root), "--limit", "1", "--set", f"{key}={value}",
                    "--out", str(tmp_path / "p.jsonl")], capsys)
    if rc == 2:
        assert "--set" in err or key in err


def _bad_numbers(bounds, kind, field) -> list:
    """Values a numeric option must refuse: past either declared bound, NaN/inf, too large for the
    type, of the wrong type (an empty list, unless the option is a list that may be empty)."""
    from toolkit.config import LENGTH_KEY

    lo, hi = bounds
    out: list = ["nan", "inf", "-inf", "1e400", "1" * 400, "{}", "true", "abc"]
    is_list = field.default_factory is not dataclasses.MISSING or isinstance(field.default, (list, tuple))
    if not is_list or field.metadata.get(LENGTH_KEY):
        out.append("[]")
    if hi is not None and hi < 2**31 - 1:
        out.append(str(int(hi) + 1 if kind is int else hi * 1.5 + 1))
    if lo is not None:
        out.append(str(int(lo) - 1 if kind is int else lo - abs(lo) * 0.5 - 1))
    if kind is int:
        out += ["2.5", str(2**40)]
    return out


def _command_for(root: str, tiny_root: Path, tmp_path: Path) -> list[str]:
    if root.startswith("plan/"):
        return ["plan", "--planner", root[5:], "--data", str(tiny_root), "--limit", "1", "--out", str(tmp_path / "p.jsonl")]
    return {"split": ["split", str(tiny_root), "--out", str(tmp_path / "s.json")],
            "export": ["export", str(tmp_path / "run")],
            "demo": ["demo", "--quick", "--out", str(tmp_path / "demo")],
            "predict": ["predict", str(tmp_path / "m.pt"), "--images", str(tiny_root), "--out", str(tmp_path / "d.json")],
            "eval": ["eval", "--predictions", str(tmp_path / "p.jsonl"), "--data", str(tiny_root), "--out", str(tmp_path / "e")],
            "synth": ["synth", "--out", str(tmp_path / "synth"), "--scenes", "1"],
            "convert": ["convert", "edges", "--data", str(tiny_root), "--out", str(tmp_path / "c")],
            "train/grasp-network": ["train", "train/grasp-network"]}[root]


def _every_numeric_key() -> list[tuple[str, str, tuple, type, object]]:
    from helpers_configs import config_roots, numeric_keys

    from toolkit.config import RANGE_KEY

    return [(root, key, f.metadata[RANGE_KEY], kind, f) for root, cls in config_roots().items()
            for key, _, f, kind in numeric_keys(cls)]


NUMERIC_KEYS = _every_numeric_key()


@settings(SETTINGS, max_examples=60)
@given(data=st.data())
def test_every_numeric_option_refuses_bad_values(data, tiny_root, tmp_path, capsys):
    """Any numeric key of any command's config, given a value past its range, NaN, inf, too large
    or of the wrong type, stops the command before any work: exit 2, one line naming the key."""
    root, key, bounds, kind, field = data.draw(st.sampled_from(NUMERIC_KEYS))
    value = data.draw(st.sampled_from(_bad_numbers(bounds, kind, field)))
    rc, err = _run(_command_for(root, tiny_root, tmp_path) + ["--set", f"{key}={value}"], capsys)
    assert rc == 2, (root, key, value, err)
    assert key.rsplit(".", 1)[-1] in err, (root, key, value, err)


# --- images, clouds, own-data files -----------------------------------------------------------

@SETTINGS
@given(data=st.binary(max_size=200), header=st.sampled_from([b"", b"\x89PNG\r\n\x1a\n", b"II*\x00"]))
def test_image_files(data, header, tiny_root, tmp_path, capsys):
    root = _copy_root(tiny_root, tmp_path / "r")
    (root / "pcd0100r.png").write_bytes(header + data)
    (root / "pcd0101d.tiff").write_bytes(header + data)
    _run(["info", str(root)], capsys)
    rc, _ = _run(["convert", "edges", "--data", str(root), "--out", str(tmp_path / "e"), "--no-progress"], capsys)
    if rc == 0:
        manifest = json.loads((tmp_path / "e" / "manifest.json").read_text())
        assert manifest["skipped"] or manifest["warnings"] or manifest["n_scenes"]
    _run(["plan", "--planner", "sbconvnet", "--data", str(root), "--out", str(tmp_path / "p.jsonl")], capsys)


PCD_HEADER = ("# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT {count}\nWIDTH {n}\n"
              "HEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {data}\n")


@SETTINGS
@given(n=st.integers(0, 40), count=st.sampled_from(["1 1 1", "2 1 1", "1"]),
       mode=st.sampled_from(["ascii", "binary", "binary_compressed", "bogus"]),
       values=st.lists(NUMBERS | st.floats(-3, 3).map(str), min_size=0, max_size=120), tail=st.binary(max_size=60))
def test_point_cloud_files(n, count, mode, values, tail, tmp_path, capsys):
    body = " ".join(values).encode() if mode == "ascii" else np.asarray(
        [float(v) if v.replace(".", "", 1).replace("-", "", 1).isdigit() else 0.0 for v in values],
        dtype=np.float32).tobytes()
    f = tmp_path / "c.pcd"
    f.write_bytes(PCD_HEADER.format(n=n, count=count, data=mode).encode() + body + tail)
    for planner in ("primitives", "cutting_plane"):
        _run(["plan", "--planner", planner, "--cloud", str(f), "--out", str(tmp_path / "g.json")], capsys)


@SETTINGS
@given(grasps=JSON_VALUE, meta=YAML_TEXT)
def test_own_data_files(grasps, meta, tiny_root, tmp_path, capsys):
    root = tmp_path / "own"
    shutil.rmtree(root, ignore_errors=True)
    (root / "rgb").mkdir(parents=True)
    (root / "grasps").mkdir()
    shutil.copy(tiny_root / "pcd0100r.png", root / "rgb" / "a.png")
    (root / "grasps" / "a.json").write_text(json.dumps(grasps))
    (root / "grasptk-data.yaml").write_bytes(meta.encode("utf-8", errors="surrogateescape"))
    _run(["info", str(root)], capsys)
    preds = tmp_path / "p.jsonl"
    preds.write_text(json.dumps({"image": "a", "grasps": []}) + "\n")
    _run(["eval", "--predictions", str(preds), "--data", str(root), "--out", str(tmp_path / "e")], capsys)
