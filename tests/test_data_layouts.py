"""The dataset boundary: layouts are detected, scenes carry their own image size and camera, and
a Cornell-layout root at 1280 x 960 and a root in the own-data layout run ``convert``, ``plan``
and ``eval`` (both protocols) end to end, in their own pixel frames."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import tifffile

from toolkit.cli import main
from toolkit.data import Camera, Dataset, Scene, detect_layout, id_sort_key, open_dataset
from toolkit.data.own import MARKER, OwnDataset, parse_grasps_json, write_own_scene
from toolkit.errors import InputFileError, UserError

N_SCENES = 4
SCALE = 2  # 640 x 480 synthetic scenes -> 1280 x 960


def _write_rects(path: Path, corners: np.ndarray) -> None:
    lines = [f"{x:.3f} {y:.3f}" for c in corners for x, y in c]
    path.write_text("\n".join(lines) + ("\n" if lines else ""))


@pytest.fixture(scope="module")
def big_root(synth_root, tmp_path_factory) -> Path:
    """The first scenes of the synthetic set upscaled 2x, as a plain Cornell-layout root (no
    synth.json, no cloud): 1280 x 960 images, depth and rectangles."""
    src = open_dataset(synth_root)
    out = tmp_path_factory.mktemp("big") / "cornell"
    (out / "01").mkdir(parents=True)
    for i in src.ids[:N_SCENES]:
        s = src.scene(i)
        rgb = cv2.resize(s.rgb(), None, fx=SCALE, fy=SCALE, interpolation=cv2.INTER_LINEAR)
        cv2.imwrite(str(out / "01" / f"{i}r.png"), rgb[:, :, ::-1])
        depth = cv2.resize(s.depth(), None, fx=SCALE, fy=SCALE, interpolation=cv2.INTER_NEAREST)
        tifffile.imwrite(out / "01" / f"{i}d.tiff", depth.astype(np.float32))
        _write_rects(out / "01" / f"{i}cpos.txt", s.positive_corners() * SCALE)
        _write_rects(out / "01" / f"{i}cneg.txt", s.negative_corners() * SCALE)
    return out


@pytest.fixture(scope="module")
def own_root(synth_root, tmp_path_factory) -> Path:
    """The first scenes of the synthetic set in the own-data layout: its camera, 16-bit mm
    range depth, grasps as JSON, object ids in objects.txt, ids that are not pcdNNNN."""
    src = open_dataset(synth_root)
    out = tmp_path_factory.mktemp("own") / "robot"
    first = src.scene(src.ids[0])
    cam = first.camera.to_dict()
    (out).mkdir(parents=True)
    (out / MARKER).write_text(f"layout: own\ncamera: {json.dumps(cam)}\ndepth_kind: range\n")
    lines, seen, picked = [], set(), []
    for i in src.ids:  # one scene per object, so that an object-wise split has 4 objects
        if src.scene(i).object.object_id not in seen:
            seen.add(src.scene(i).object.object_id)
            picked.append(i)
    for k, i in enumerate(picked[:N_SCENES]):
        s = src.scene(i)
        name = f"shelf_{k + 1}"
        write_own_scene(out, name, s.rgb(), s.positive_corners(), s.depth())
        lines.append(f"{name} {s.object.object_id} {s.object.category}")
    (out / "objects.txt").write_text("\n".join(lines) + "\n")
    return out


def test_layouts_are_detected_and_answer_the_protocols(synth_root, big_root, own_root):
    assert detect_layout(synth_root) == "synthetic"
    assert detect_layout(big_root) == "cornell"
    assert detect_layout(own_root) == "own"
    for root, size in ((synth_root, (640, 480)), (big_root, (1280, 960)), (own_root, (640, 480))):
        ds = open_dataset(root)
        assert isinstance(ds, Dataset)
        scene = ds.scene(ds.ids[0])
        assert isinstance(scene, Scene)
        assert scene.image_size_wh == size
        assert scene.rgb().shape == (size[1], size[0], 3)
    syn = open_dataset(synth_root).scene(open_dataset(synth_root).ids[0])
    assert isinstance(syn.camera, Camera) and syn.mask().shape == (480, 640) and syn.mask().any()
    assert open_dataset(big_root).scene("pcd0100" if "pcd0100" in open_dataset(big_root) else
                                        open_dataset(big_root).ids[0]).camera is None
    own = open_dataset(own_root)
    assert own.ids == ["shelf_1", "shelf_2", "shelf_3", "shelf_4"]
    assert own.scene("shelf_1").camera == syn.camera and own.scene("shelf_1").depth_kind == "range"
    assert set(v.object_id for v in own.objects.values())


def test_own_layout_depth_round_trip_and_grasps(synth_root, own_root):
    src = open_dataset(synth_root)
    want = src.scene(src.ids[0])  # the first object's first scene
    got = open_dataset(own_root).scene("shelf_1")
    np.testing.assert_allclose(got.positive_corners(), want.positive_corners(), atol=1e-3)
    d_own, d_src = got.depth(), want.depth()
    ok = np.isfinite(d_own) & np.isfinite(d_src) & (d_src > 0)
    assert ok.mean() > 0.5
    np.testing.assert_allclose(d_own[ok], d_src[ok], atol=6e-4)  # stored as whole millimetres


def test_own_layout_bad_input_names_the_file(tmp_path):
    (tmp_path / MARKER).write_text("camera: {fx: 1}\n")
    with pytest.raises(UserError, match="fx, fy, cx, cy"):
        OwnDataset(tmp_path)
    (tmp_path / MARKER).write_text("depth_kind: sideways\n")
    with pytest.raises(UserError, match="depth_kind"):
        OwnDataset(tmp_path)
    (tmp_path / MARKER).write_text("bogus: 1\n")
    with pytest.raises(UserError, match="bogus"):
        OwnDataset(tmp_path)
    (tmp_path / MARKER).write_text("{}\n")
    with pytest.raises(UserError, match="no images"):
        OwnDataset(tmp_path)
    with pytest.raises(InputFileError, match="x, y, angle_rad"):
        parse_grasps_json('[{"x": 1}]', "g.json")
    with pytest.raises(InputFileError, match="not valid JSON"):
        parse_grasps_json("{", "g.json")
    pos, neg = parse_grasps_json('{"positive": [{"x": 10, "y": 20, "angle_rad": 0, "width": 40, "height": 10}]}')
    assert pos.shape == (1, 4, 2) and len(neg) == 0
    np.testing.assert_allclose(pos[0].mean(axis=0), [10, 20])


def test_ids_sort_naturally():
    assert sorted(["img10", "img2", "img1"], key=id_sort_key) == ["img1", "img2", "img10"]
    assert sorted(["pcd1000", "pcd0999", "pcd0100"], key=id_sort_key) == ["pcd0100", "pcd0999", "pcd1000"]


def _labels(dataset: Path) -> dict[str, np.ndarray]:
    """Label file stem -> ``(N, 8)`` normalised OBB corners (``(N, 4)`` boxes for detect labels)."""
    out = {}
    for f in (dataset / "labels").rglob("*.txt"):
        rows = [list(map(float, line.split()[1:])) for line in f.read_text().splitlines() if line.strip()]
        out[f.stem] = np.asarray(rows, dtype=np.float64).reshape(len(rows), -1) if rows else np.zeros((0, 8))
    return out


@pytest.mark.slow
def test_convert_plan_and_eval_at_1280x960(big_root, synth_root, tmp_path):
    ds = open_dataset(big_root)
    # grasp labels: normalised by the scene's own size, so they map back onto the 2x rectangles
    assert main(["convert", "grasps", "--data", str(big_root), "--out", str(tmp_path / "g"), "--part", "all",
                 "--no-progress"]) == 0
    for image_id, rows in _labels(tmp_path / "g").items():
        px = rows.reshape(-1, 4, 2) * np.array([1280.0, 960.0])
        gt = ds.scene(image_id).positive_corners()
        centres = gt.mean(axis=1)
        for c in px.mean(axis=1):
            assert np.min(np.linalg.norm(centres - c, axis=1)) < 1.0
    for kind in ("edges", "objects"):
        assert main(["convert", kind, "--data", str(big_root), "--out", str(tmp_path / kind), "--part", "all",
                     "--no-progress"]) == 0
        manifest = json.loads((tmp_path / kind / "manifest.json").read_text())
        assert not manifest["skipped"], manifest["skipped"]
    # plan in the big frame; both protocols score with the scene's own size
    for planner in ("features", "sbconvnet", "primitives"):
        out = tmp_path / f"{planner}.jsonl"
        assert main(["plan", "--planner", planner, "--data", str(big_root), "--out", str(out)]) == 0
        recs = [json.loads(line) for line in out.read_text().splitlines()]
        assert len(recs) == N_SCENES
        planned = [r for r in recs if r["grasps"]]
        assert planned, planner
        for r in planned:
            g = r["grasps"][0]
            gt_centre = ds.scene(r["image"]).positive_corners().reshape(-1, 2).mean(axis=0)
            assert np.hypot(g["x"] - gt_centre[0], g["y"] - gt_centre[1]) < 150, (planner, r["image"])
        for protocol in ("full", "crop"):
            ev = tmp_path / f"ev-{planner}-{protocol}"
            assert main(["eval", "--predictions", str(out), "--data", str(big_root), "--protocol", protocol,
                         "--out", str(ev)]) == 0
            m = json.loads((ev / "metrics.json").read_text())
            assert m["n_images"] == N_SCENES and m["protocol"] == protocol
    # the features planner finds the same grasps on the upscaled scenes as on the originals
    small = tmp_path / "small.jsonl"
    assert main(["plan", "--planner", "features", "--data", str(synth_root), "--limit", str(N_SCENES),
                 "--out", str(small)]) == 0
    a = {json.loads(x)["image"]: json.loads(x)["grasps"] for x in small.read_text().splitlines()}
    b = {json.loads(x)["image"]: json.loads(x)["grasps"] for x in (tmp_path / "features.jsonl").read_text().splitlines()}
    close = [abs(b[i][0]["x"] - SCALE * a[i][0]["x"]) < 12 and abs(b[i][0]["y"] - SCALE * a[i][0]["y"]) < 12
             for i in a if a[i] and b.get(i)]
    assert close and np.mean(close) >= 0.5


def test_convert_plan_and_eval_on_the_own_layout(own_root, tmp_path):
    for kind in ("edges", "objects", "grasps"):
        assert main(["convert", kind, "--data", str(own_root), "--out", str(tmp_path / kind), "--part", "all",
                     "--no-progress"]) == 0
        manifest = json.loads((tmp_path / kind / "manifest.json").read_text())
        assert not manifest["skipped"], manifest["skipped"]
        assert sorted(_labels(tmp_path / kind)) == ["shelf_1", "shelf_2", "shelf_3", "shelf_4"]
    for planner in ("features", "sbconvnet", "cutting_plane"):
        out = tmp_path / f"{planner}.jsonl"
        assert main(["plan", "--planner", planner, "--data", str(own_root), "--out", str(out)]) == 0
        recs = [json.loads(line) for line in out.read_text().splitlines()]
        assert [r["image"] for r in recs] == ["shelf_1", "shelf_2", "shelf_3", "shelf_4"]
        assert any(r["grasps"] for r in recs), planner
        for protocol in ("full", "crop"):
            assert main(["eval", "--predictions", str(out), "--data", str(own_root), "--protocol", protocol,
                         "--out", str(tmp_path / f"ev-{planner}-{protocol}")]) == 0
    assert main(["split", str(own_root), "--kind", "object", "--folds", "2", "--out", str(tmp_path / "s.json")]) == 0
    assert main(["eval", "--planner", "features", "--data", str(own_root), "--split", str(tmp_path / "s.json"),
                 "--protocol", "both", "--no-progress", "--out", str(tmp_path / "cv")]) == 0
    m = json.loads((tmp_path / "cv" / "metrics.json").read_text())
    assert m["n_images"] == N_SCENES and set(m["runs"][0]["modes"]) == {"full/exact", "crop/exact"}


def test_info_reports_layout_size_camera_and_json_grasps(own_root, big_root, capsys):
    assert main(["info", str(own_root), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["layout"] == "own" and info["image_sizes"] == {"640x480": N_SCENES}
    assert info["camera"]["fx"] > 0 and info["positive"] > 0 and not info["problems"]
    assert main(["info", str(big_root), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["layout"] == "cornell" and info["image_sizes"] == {"1280x960": N_SCENES}
    assert info["camera"]["source"] == "nominal"  # no intrinsics: Cornell's model is what the 3D planners use


def test_info_sums_up_own_scenes_without_a_positive_grasp_in_one_line(own_root, tmp_path, capsys):
    import shutil

    root = tmp_path / "own"
    shutil.copytree(own_root, root)
    (root / "grasps" / "shelf_1.json").unlink()  # no grasps file
    (root / "grasps" / "shelf_2.json").write_text(json.dumps({"positive": []}) + "\n")  # an empty one
    assert main(["info", str(root), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    lines = [w for w in info["warnings"] if "without a positive grasp" in w]
    assert lines == ["2 scene(s) without a positive grasp (they cannot be scored): shelf_1, shelf_2"]
    assert not info["problems"]
