"""`grasptk eval` and `grasptk info` end to end on the real Cornell sample."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from toolkit.cli import main
from toolkit.geometry import GraspArray


def write_predictions_from_gt(root, path, shift_px=0.0, first_only=True):
    from toolkit.cornell import CornellDataset

    ds = CornellDataset(root)
    lines = []
    for i in ds.ids:
        pos = ds.scene(i).positives()
        data = pos.data.copy()
        data[:, 0] += shift_px
        grasps = list(GraspArray(data[:1] if first_only else data))
        lines.append(json.dumps({"image": i, "grasps": [g.to_dict() for g in grasps]}))
    path.write_text("\n".join(lines) + "\n")
    return ds


def test_eval_own_ground_truth_scores_one(cornell_sample, tmp_path, capsys):
    preds = tmp_path / "gt.jsonl"
    ds = write_predictions_from_gt(cornell_sample, preds)
    out = tmp_path / "ev"
    assert main(["eval", "--predictions", str(preds), "--cornell", str(cornell_sample), "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["accuracy"] == 1.0
    assert m["n_images"] == len(ds.ids) == 30
    assert set(m["per_image"]) == set(ds.ids) and all(m["per_image"].values())
    assert m["iou_mode"] == "exact"
    html = (out / "report.html").read_text()
    assert "data:image/png;base64" in html and "data:image/jpeg;base64" in html
    # raster mode and the crop protocol agree on own ground truth
    out2 = tmp_path / "ev2"
    assert main(["eval", "--predictions", str(preds), "--cornell", str(cornell_sample), "--out", str(out2),
                 "--iou", "raster", "--protocol", "crop"]) == 0
    m2 = json.loads((out2 / "metrics.json").read_text())
    assert m2["accuracy"] == 1.0 and m2["iou_mode"] == "raster" and m2["protocol"] == "crop"


def test_eval_shifted_rectangles_score_zero(cornell_sample, tmp_path):
    preds = tmp_path / "shifted.jsonl"
    write_predictions_from_gt(cornell_sample, preds, shift_px=150.0)
    out = tmp_path / "ev"
    assert main(["eval", "--predictions", str(preds), "--cornell", str(cornell_sample), "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["accuracy"] == 0.0 and not any(m["per_image"].values())


def test_eval_iou_threshold_flag_decides_a_small_shift(cornell_sample, tmp_path):
    preds = tmp_path / "shifted.jsonl"
    write_predictions_from_gt(cornell_sample, preds, shift_px=3.0)
    accuracy = {}
    for name, extra in (("loose", []), ("strict", ["--iou-threshold", "0.95"])):
        out = tmp_path / name
        assert main(["eval", "--predictions", str(preds), "--cornell", str(cornell_sample), "--out", str(out),
                     *extra]) == 0
        m = json.loads((out / "metrics.json").read_text())
        accuracy[name] = m["accuracy"]
        assert m["options"]["iou_threshold"] == (0.95 if extra else 0.25)
    assert accuracy == {"loose": 1.0, "strict": 0.0}


def test_eval_missing_images_fail_and_are_listed(cornell_sample, tmp_path):
    preds = tmp_path / "gt.jsonl"
    write_predictions_from_gt(cornell_sample, preds)
    lines = preds.read_text().splitlines()[:10]
    preds.write_text("\n".join(lines) + "\n")
    out = tmp_path / "ev"
    assert main(["eval", "--predictions", str(preds), "--cornell", str(cornell_sample), "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["accuracy"] == pytest.approx(10 / 30)
    assert len(m["missing_predictions"]) == 20


@pytest.mark.parametrize(
    "line, needle",
    [
        ("not json", "not JSON"),
        ('{"image": "pcd9999", "grasps": []}', "not in the dataset"),
        ('{"image": "pcd0100", "grasps": [{"x": 1, "y": 2, "angle_rad": 0, "width": 3}]}', '"height"'),
        ('{"image": "pcd0100", "grasps": [{"x": NaN, "y": 2, "angle_rad": 0, "width": 3, "height": 1}]}', "finite"),
        ('{"image": "pcd0100"}', "grasps"),
    ],
)
def test_eval_bad_predictions_exit_2_naming_the_line(cornell_sample, tmp_path, capsys, line, needle):
    preds = tmp_path / "bad.jsonl"
    preds.write_text('{"image": "pcd0101", "grasps": []}\n' + line + "\n")
    code = main(["eval", "--predictions", str(preds), "--cornell", str(cornell_sample), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2
    assert f"{preds}:2" in err and needle in err
    assert "Traceback" not in err
    assert not (tmp_path / "o" / "metrics.json").exists()


def test_eval_with_split_scores_only_the_part(cornell_sample, tmp_path):
    preds = tmp_path / "gt.jsonl"
    write_predictions_from_gt(cornell_sample, preds)
    split = tmp_path / "split.json"
    assert main(["split", str(cornell_sample), "--kind", "image", "--folds", "5", "--seed", "0", "--out", str(split)]) == 0
    out = tmp_path / "ev"
    assert main(["eval", "--predictions", str(preds), "--cornell", str(cornell_sample), "--split", str(split),
                 "--fold", "1", "--part", "test", "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    from toolkit.cornell.splits import load_split

    assert sorted(m["per_image"]) == sorted(load_split(split).part(1, "test"))
    assert m["accuracy"] == 1.0


def test_info_counts_on_sample(cornell_sample, capsys):
    assert main(["info", str(cornell_sample), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["scenes"] == 30
    assert info["missing"]["cloud"] == 30
    texts = [p.read_text() for p in sorted((cornell_sample / "01").glob("pcd*cpos.txt"))]
    n_lines = sum(len([ln for ln in t.splitlines() if ln.strip()]) for t in texts)
    assert info["positive"] + info["dropped_nan"] == n_lines // 4


def test_info_lists_problems_and_strict_exits_2(cornell_sample, tmp_path, capsys):
    root = tmp_path / "root"
    shutil.copytree(cornell_sample / "01", root / "01")
    (root / "01" / "pcd0101cpos.txt").write_text("1 2\n3 4\n5 6\n")  # 3 lines: not a rectangle
    (root / "01" / "pcd0102r.png").write_bytes(b"not a png")
    assert main(["info", str(root), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    files = {p["file"] for p in info["problems"]}
    assert any(f.endswith("pcd0101cpos.txt") for f in files)
    assert any(f.endswith("pcd0102r.png") for f in files)
    assert main(["info", str(root), "--strict"]) == 2


def test_info_warns_of_a_scene_without_its_image_and_reports_unusable_depth(cornell_sample, tmp_path, capsys):
    import tifffile

    root = tmp_path / "root"
    (root / "01").mkdir(parents=True)
    for i in ("pcd0100", "pcd0101", "pcd0102", "pcd0103"):
        for f in (cornell_sample / "01").glob(f"{i}*"):
            shutil.copy2(f, root / "01" / f.name)
    (root / "01" / "pcd0100r.png").unlink()
    tifffile.imwrite(root / "01" / "pcd0101d.tiff", np.ones((240, 320), np.float32))
    tifffile.imwrite(root / "01" / "pcd0102d.tiff", np.full((480, 640), np.nan, np.float32))
    (root / "01" / "pcd0101cpos.txt").write_text("")  # no positive rectangle
    cpos = root / "01" / "pcd0102cpos.txt"
    cpos.write_text(cpos.read_text() + "NaN NaN\n" * 4)  # one rectangle with NaN corners
    assert main(["info", str(root), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    problems = {p["file"].rsplit("/", 1)[-1]: p["reason"] for p in info["problems"]}
    assert any(w.startswith("pcd0100: no r.png image") for w in info["warnings"])  # the clouds' planners can use it
    assert any(w.endswith("pcd0101cpos.txt: no positive rectangle (the scene cannot be scored)") for w in info["warnings"])
    assert any(w.endswith("pcd0102cpos.txt: 1 rectangle(s) with a NaN corner, not counted") for w in info["warnings"])
    assert "pcd0100" not in problems
    assert problems["pcd0101d.tiff"] == "depth is 320 x 240, the image 640 x 480"
    assert "no valid depth value" in problems["pcd0102d.tiff"]
    assert not any(k.startswith("pcd0103") for k in problems)  # a good scene stays quiet
    assert not any("pcd0103" in w for w in info["warnings"])
    assert main(["info", str(root), "--strict"]) == 2


def test_cli_help_lists_commands_and_unknown_command_exits_2(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for cmd in ("info", "eval", "split", "bench"):
        assert cmd in out
    with pytest.raises(SystemExit) as exc:
        main(["eval", "--help"])
    assert exc.value.code == 0
    assert "--predictions" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exc:
        main(["frobnicate"])
    assert exc.value.code == 2


def test_no_problem_when_scene_has_no_depth(cornell_sample, tmp_path):
    root = tmp_path / "r"
    (root / "01").mkdir(parents=True)
    for f in ("pcd0100r.png", "pcd0100cpos.txt"):
        shutil.copy(cornell_sample / "01" / f, root / "01" / f)
    from toolkit.cornell import CornellDataset

    s = CornellDataset(root).scene("pcd0100")
    assert s.depth() is None and s.cloud() is None and s.background_rgb() is None
    assert s.negatives() is not None and len(s.negatives()) == 0
    assert np.asarray(s.positive_corners()).shape[1:] == (4, 2)


def test_info_segment_records_cue_and_confidence_per_scene(cornell_sample, tmp_path, capsys):
    root = tmp_path / "root"
    (root / "01").mkdir(parents=True)
    for f in sorted((cornell_sample / "01").glob("pcd010[0-2]*")):
        shutil.copy(f, root / "01" / f.name)
    assert main(["info", str(root), "--json", "--segment"]) == 0
    seg = json.loads(capsys.readouterr().out)["segmentation"]
    assert seg["scenes"] == 3 and len(seg["per_scene"]) == 3
    for row in seg["per_scene"]:
        assert row["cue"] in ("depth+rgb", "depth", "rgb", "rgb (depth apart)", "background", "background+depth")
        assert 0.0 <= row["confidence"] <= 1.0 and row["area_px"] > 0
    assert sum(seg["cues"].values()) == 3
    assert main(["info", str(root), "--segment"]) == 0
    assert "median confidence" in capsys.readouterr().out


def test_eval_skips_a_scene_whose_ground_truth_is_malformed_and_names_the_file(cornell_sample, tmp_path, capsys):
    """One bad cpos file leaves its scene out of the scores (named, with the line) instead of
    stopping the evaluation, in both modes; the other scenes are scored."""
    root = tmp_path / "root"
    (root / "01").mkdir(parents=True)
    ids = ["pcd0100", "pcd0101", "pcd0102"]
    for i in ids:
        for f in (cornell_sample / "01").glob(f"{i}*"):
            shutil.copy2(f, root / "01" / f.name)
    preds = tmp_path / "gt.jsonl"
    write_predictions_from_gt(root, preds)
    bad = root / "01" / "pcd0101cpos.txt"
    bad.write_text("\n".join(bad.read_text().splitlines()[:7]) + "\n")  # 7 lines: not a multiple of 4
    out = tmp_path / "ev"
    assert main(["eval", "--predictions", str(preds), "--cornell", str(root), "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "not scored pcd0101" in err and "pcd0101cpos.txt" in err and "multiple of 4" in err
    m = json.loads((out / "metrics.json").read_text())
    assert m["n_images"] == 2 and m["accuracy"] == 1.0 and m["no_ground_truth"] == ["pcd0101"]
    assert "pcd0101cpos.txt" in m["unreadable_ground_truth"]["pcd0101"]
    assert "Images not scored" in (out / "report.html").read_text()

    split = tmp_path / "split.json"
    assert main(["split", str(root), "--kind", "image", "--folds", "3", "--out", str(split)]) == 0
    capsys.readouterr()
    ev = tmp_path / "planners"
    assert main(["eval", "--planner", "features", "--cornell", str(root), "--split", str(split),
                 "--out", str(ev), "--no-progress"]) == 0
    assert "not scored pcd0101" in capsys.readouterr().err
    pm = json.loads((ev / "metrics.json").read_text())
    assert list(pm["unreadable_ground_truth"]) == ["pcd0101"]
    mode = pm["runs"][0]["modes"]["full/exact"]
    assert mode["n_images"] == 2  # the two readable scenes scored, the third left out
    assert "Not scored pcd0101" in (ev / "summary.md").read_text()
    assert "Images not scored (unreadable ground truth)" in (ev / "report.html").read_text()


def test_eval_planner_rejects_a_split_naming_unknown_scenes_before_planning(cornell_sample, tmp_path, capsys):
    split = tmp_path / "split.json"
    assert main(["split", str(cornell_sample), "--kind", "image", "--folds", "3", "--out", str(split)]) == 0
    split.write_text(split.read_text().replace('"pcd0129"', '"pcd9999"'))  # a scene of another root
    capsys.readouterr()
    out = tmp_path / "ev"
    assert main(["eval", "--planner", "features", "--cornell", str(cornell_sample), "--split", str(split),
                 "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "split.json" in err and "pcd9999" in err and "not under" in err
    assert not (out / "predictions").exists()  # nothing planned
