"""grasptk convert: layout, manifest, resume, bad input, --strict, CVAT and DOTA round trips."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from toolkit.cli import main
from toolkit.geometry import Grasp2D, angle_diff, parse_obb_line
from toolkit.labels.dataset import ConvertConfig, assign_parts, run_conversion
from toolkit.labels.grasps import label_line_to_grasp
from toolkit.labels.review import export_cvat, import_cvat

H, W = 480, 640
N_SCENES = 5


def draw_scene(k: int) -> np.ndarray:
    img = np.full((H, W, 3), 228, np.uint8)
    img[:, :30] = 60
    # a dark 100 x 60 rectangle, shifted per scene
    x0, y0 = 260 + 5 * k, 200 + 3 * k
    img[y0:y0 + 60, x0:x0 + 100] = (30, 50, 140)
    return img


def cpos_text(k: int) -> str:
    g = Grasp2D(310 + 5 * k, 230 + 3 * k, 0.0, 80, 30)
    return "".join(f"{x:.2f} {y:.2f} \r\n" for x, y in g.corners())


@pytest.fixture()
def fake_root(tmp_path: Path) -> Path:
    root = tmp_path / "cornell" / "01"
    root.mkdir(parents=True)
    for k in range(N_SCENES):
        i = 100 + k
        cv2.imwrite(str(root / f"pcd0{i}r.png"), draw_scene(k)[..., ::-1])
        (root / f"pcd0{i}cpos.txt").write_text(cpos_text(k))
        (root / f"pcd0{i}cneg.txt").write_text("")
    return root.parent


def break_scenes(root: Path) -> None:
    (root / "01" / "pcd0101r.png").write_bytes(b"not a png")
    (root / "01" / "pcd0102cpos.txt").write_text("1 2\n3 x\n5 6\n7 8\n")


def test_assign_parts_default_and_all():
    ids = [f"pcd{i:04d}" for i in range(100, 200)]
    parts, _ = assign_parts(ids)
    counts = {p: sum(v == p for v in parts.values()) for p in ("train", "val", "test")}
    assert counts == {"train": 80, "val": 10, "test": 10}
    assert parts == assign_parts(ids)[0]  # seeded
    assert set(assign_parts(ids, part="all")[0].values()) == {"train"}


def test_edges_layout_manifest_and_labels(fake_root, tmp_path):
    out = tmp_path / "ds"
    m = run_conversion("edges", fake_root, out, ConvertConfig(), part="all", overlays=True, fmt="dota")
    data = yaml.safe_load((out / "data.yaml").read_text())
    assert Path(data["path"]).is_absolute() and data["names"] == {0: "edge", 1: "corner"}
    assert data["train"] == "images/train" and data["val"] == "images/train"
    assert len(m["scenes"]) == N_SCENES and m["skipped"] == []
    rec = m["scenes"]["pcd0100"]
    assert rec["part"] == "train" and rec["mask_source"] == "rgb"
    assert rec["counts"] == {"edge": 4, "corner": 4}
    assert (out / rec["image"]).is_file() and (out / rec["label"]).is_file()
    lines = (out / rec["label"]).read_text().splitlines()
    corners = [parse_obb_line(ln, W, H)[1] for ln in lines if ln.startswith("1 ")]
    centres = sorted(tuple(np.round(c.mean(axis=0))) for c in corners)
    assert centres == sorted([(260.0, 200.0), (360.0, 200.0), (260.0, 260.0), (360.0, 260.0)])
    assert (out / "overlays" / "contact_sheet.png").is_file()
    dota = (out / "labelTxt" / "train" / "pcd0100.txt").read_text().splitlines()
    assert len(dota) == 8 and dota[0].split()[-2] in ("edge", "corner") and dota[0].split()[-1] == "0"
    saved = json.loads((out / "manifest.json").read_text())
    assert saved["toolkit_version"] and saved["config"]["edges"]["min_edge_len_px"] > 0


def test_grasps_labels_round_trip(fake_root, tmp_path):
    out = tmp_path / "g"
    m = run_conversion("grasps", fake_root, out, ConvertConfig(), part="all")
    rec = m["scenes"]["pcd0100"]
    assert rec["mask_source"] is None and rec["counts"] == {"grasp": 1, "grasp_short": 0}
    g = label_line_to_grasp((out / rec["label"]).read_text().strip(), W, H)
    assert (g.x, g.y) == pytest.approx((310, 230), abs=1e-3) and g.width == pytest.approx(80, abs=1e-3)
    assert angle_diff(g.angle_rad, 0.0) < 1e-4


def test_objects_without_ztxt_single_class(fake_root, tmp_path):
    m = run_conversion("objects", fake_root, tmp_path / "o", ConvertConfig(), part="all")
    assert m["names"] == ["object"]
    assert any("z.txt" in w for w in m["warnings"])
    line = (tmp_path / "o" / m["scenes"]["pcd0100"]["label"]).read_text().split()
    assert line[0] == "0"
    cx, cy, w, h = (float(v) for v in line[1:])
    assert (cx * W, cy * H, w * W, h * H) == pytest.approx((310, 230, 100, 60), abs=1.5)


def test_bad_scenes_skipped_and_listed(fake_root, tmp_path):
    break_scenes(fake_root)
    m = run_conversion("grasps", fake_root, tmp_path / "g", ConvertConfig(), part="all")
    skipped = {s["scene"]: s["reason"] for s in m["skipped"]}
    assert set(skipped) == {"pcd0101", "pcd0102"}
    assert "pcd0102cpos.txt" in skipped["pcd0102"]
    assert len(m["scenes"]) == N_SCENES - 2


def test_cli_strict_exit_2_and_warning_exit_0(fake_root, tmp_path, capsys):
    break_scenes(fake_root)
    args = ["convert", "grasps", "--cornell", str(fake_root), "--part", "all"]
    assert main(args + ["--out", str(tmp_path / "a")]) == 0
    assert "skipped" in capsys.readouterr().err
    assert main(args + ["--out", str(tmp_path / "b"), "--strict"]) == 2
    assert "pcd0101" in capsys.readouterr().err


def test_strict_stop_still_writes_the_manifest(fake_root, tmp_path):
    break_scenes(fake_root)
    out = tmp_path / "strict"
    assert main(["convert", "grasps", "--cornell", str(fake_root), "--part", "all", "--out", str(out), "--strict"]) == 2
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["interrupted"] is True and "pcd0101" in manifest["error"]
    assert "pcd0100" in manifest["scenes"]  # what was finished before the stop is listed


def test_a_full_disk_skips_the_scene_and_the_run_goes_on(fake_root, tmp_path, monkeypatch):
    """ENOSPC while one scene is written: that scene is skipped with the reason, what it had written
    is removed (no image without its label), every other scene is converted, the manifest says so."""
    import errno

    import toolkit.labels.dataset as dataset

    real = dataset.atomic_write_text

    def full_for_one(path, text):
        if Path(path).name == "pcd0102.txt":
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        return real(path, text)

    monkeypatch.setattr(dataset, "atomic_write_text", full_for_one)
    out = tmp_path / "ds"
    m = run_conversion("edges", fake_root, out, ConvertConfig(), part="all")
    assert [s["scene"] for s in m["skipped"]] == ["pcd0102"]
    assert "No space left on device" in m["skipped"][0]["reason"] and "pcd0102.txt" in m["skipped"][0]["reason"]
    assert len(m["scenes"]) == N_SCENES - 1
    assert not (out / "images" / "train" / "pcd0102.png").exists()
    monkeypatch.setattr(dataset, "atomic_write_text", real)  # space again: a re-run fills the gap
    again = run_conversion("edges", fake_root, out, ConvertConfig(), part="all")
    assert again["skipped"] == [] and again["n_resumed"] == N_SCENES - 1


def test_resume_skips_finished_and_overwrite_redoes(fake_root, tmp_path):
    out = tmp_path / "ds"
    first = run_conversion("edges", fake_root, out, ConvertConfig(), part="all")
    assert first["n_resumed"] == 0
    label = out / first["scenes"]["pcd0100"]["label"]
    label.write_text("")  # a hand edit survives a plain re-run ...
    again = run_conversion("edges", fake_root, out, ConvertConfig(), part="all")
    assert again["n_resumed"] == N_SCENES and label.read_text() == ""
    redo = run_conversion("edges", fake_root, out, ConvertConfig(), part="all", overwrite=True)
    assert redo["n_resumed"] == 0 and label.read_text() != ""  # ... and --overwrite redoes it
    run_conversion("edges", fake_root, out, ConvertConfig(), part="all", overwrite=True)
    leftovers = [p for p in out.rglob(".*") if p.is_file()]
    assert leftovers == []  # no hidden temporary links or files pile up across --overwrite runs


def test_workers_give_identical_labels(fake_root, tmp_path):
    a = run_conversion("edges", fake_root, tmp_path / "a", ConvertConfig(), workers=1)
    b = run_conversion("edges", fake_root, tmp_path / "b", ConvertConfig(), workers=2)
    assert a["scenes"] == b["scenes"]
    for rec in a["scenes"].values():
        assert (tmp_path / "a" / rec["label"]).read_bytes() == (tmp_path / "b" / rec["label"]).read_bytes()


def test_cvat_round_trip(fake_root, tmp_path):
    out = tmp_path / "ds"
    run_conversion("edges", fake_root, out, ConvertConfig(), part="all")
    labels = {p.name: p.read_text() for p in (out / "labels" / "train").glob("*.txt")}
    xml = tmp_path / "annotations.xml"
    res = export_cvat(out, xml)
    assert res["images"] == N_SCENES and res["boxes"] == 8 * N_SCENES
    text = xml.read_text()
    assert "<version>1.1</version>" in text and 'rotation="' in text
    # unchanged import: same geometry back
    import_cvat(out, xml)
    for name, before in labels.items():
        after = (out / "labels" / "train" / name).read_text()
        for la, lb in zip(before.splitlines(), after.splitlines()):
            ca, pa = parse_obb_line(la, W, H)
            cb, pb = parse_obb_line(lb, W, H)
            assert ca == cb
            # same rectangle (vertex order may start elsewhere)
            assert np.allclose(np.sort(pa, axis=0), np.sort(pb, axis=0), atol=0.01)
    # a correction: drop every corner of pcd0100, recorded in the manifest
    import xml.etree.ElementTree as ET

    tree = ET.parse(xml)
    for im in tree.getroot().iter("image"):
        if im.get("name") == "train/pcd0100.png":
            for bx in list(im):
                if bx.get("label") == "corner":
                    im.remove(bx)
    tree.write(xml)
    entry = import_cvat(out, xml)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["corrections"][-1] == entry
    assert manifest["scenes"]["pcd0100"]["corrected"] is True
    assert manifest["scenes"]["pcd0100"]["counts"] == {"edge": 4, "corner": 0}
    assert len((out / "labels" / "train" / "pcd0100.txt").read_text().splitlines()) == 4


def test_cvat_rotation_convention(tmp_path, fake_root):
    """A box at +30 degrees (clockwise on screen) exports rotation=30."""
    out = tmp_path / "g"
    run_conversion("grasps", fake_root, out, ConvertConfig(), part="all")
    g = Grasp2D(320, 240, math.radians(30), 80, 20)
    from toolkit.labels.grasps import grasp_to_label_line

    (out / "labels" / "train" / "pcd0100.txt").write_text(grasp_to_label_line(g, W, H) + "\n")
    export_cvat(out, tmp_path / "a.xml")
    import xml.etree.ElementTree as ET

    box = next(im for im in ET.parse(tmp_path / "a.xml").getroot().iter("image")
               if im.get("name") == "train/pcd0100.png").find("box")
    assert float(box.get("rotation")) == pytest.approx(30, abs=1e-3)
    assert float(box.get("xbr")) - float(box.get("xtl")) == pytest.approx(80, abs=1e-3)


def test_objects_with_ztxt_use_household_map(fake_root, tmp_path):
    cats = ["mug", "Water_Bottle", "toy star", "marker", "zorblax"]
    (fake_root / "z.txt").write_text("".join(f"{100 + k} {k} {c} 01/pcd0{100 + k}r.png\n" for k, c in enumerate(cats)))
    m = run_conversion("objects", fake_root, tmp_path / "o", ConvertConfig(), part="all")
    names = m["names"]
    assert "cup" in names and names[-1] == "other"
    got = {i: r["class"] for i, r in m["scenes"].items()}
    assert got == {"pcd0100": "cup", "pcd0101": "bottle", "pcd0102": "toy", "pcd0103": "writing_tool",
                   "pcd0104": "other"}
    assert any("zorblax" in w for w in m["warnings"])
    first = (tmp_path / "o" / m["scenes"]["pcd0100"]["label"]).read_text().split()[0]
    assert names[int(first)] == "cup"


def test_parts_from_split_file(fake_root, tmp_path):
    from toolkit.cornell.splits import make_image_split, save_split

    split = make_image_split([f"pcd0{100 + k}" for k in range(N_SCENES)], folds=5, seed=1, val_fraction=0.25)
    path = tmp_path / "split.json"
    save_split(split, path)
    m = run_conversion("grasps", fake_root, tmp_path / "g", ConvertConfig(), split=str(path), fold=2)
    for p in ("train", "val", "test"):
        ids = sorted(i for i, r in m["scenes"].items() if r["part"] == p)
        assert ids == split.part(2, p)
        for i in ids:
            assert (tmp_path / "g" / "labels" / p / f"{i}.txt").is_file()
    only_test = run_conversion("grasps", fake_root, tmp_path / "t", ConvertConfig(), split=str(path), fold=2,
                               part="test")
    assert set(only_test["scenes"]) == set(split.part(2, "test"))


def test_grasp_labels_leave_out_rectangles_outside_the_image_and_warn_about_empty_files(fake_root, tmp_path):
    d = fake_root / "01"
    far = Grasp2D(1e6, 230.0, 0.0, 80, 30)  # a corrupt coordinate: centred far outside the image
    (d / "pcd0100cpos.txt").write_text(cpos_text(0) + "".join(f"{x:.2f} {y:.2f}\n" for x, y in far.corners()))
    (d / "pcd0101cpos.txt").write_text("")
    (d / "pcd0102cpos.txt").write_text(cpos_text(2) + "NaN NaN\n" * 4)
    out = tmp_path / "g"
    m = run_conversion("grasps", fake_root, out, ConvertConfig(), part="all")
    assert len(m["scenes"]) == N_SCENES  # nothing skipped: the scenes are labelled from what is valid
    assert len((out / "labels" / "train" / "pcd0100.txt").read_text().splitlines()) == 1
    warns = "\n".join(m["warnings"])
    assert "pcd0100cpos.txt: rectangle 2 centred at (1000000.0, 230.0) lies outside the 640 x 480 image" in warns
    assert "pcd0101cpos.txt: no positive rectangle; the scene's label file is empty" in warns
    assert "pcd0102cpos.txt: 1 rectangle(s) with a NaN corner left out" in warns
    assert not any("pcd0103" in w for w in m["warnings"])


def test_an_unusable_depth_file_is_named_when_the_mask_comes_from_colour(fake_root, tmp_path):
    import tifffile

    tifffile.imwrite(fake_root / "01" / "pcd0100d.tiff", np.ones((240, 320), np.float32))
    tifffile.imwrite(fake_root / "01" / "pcd0101d.tiff", np.full((H, W), np.nan, np.float32))
    m = run_conversion("edges", fake_root, tmp_path / "e", ConvertConfig(), part="all")
    assert len(m["scenes"]) == N_SCENES and m["scenes"]["pcd0100"]["mask_source"] == "rgb"
    warns = "\n".join(m["warnings"])
    assert "pcd0100d.tiff: depth is 320 x 240, the image 640 x 480; the mask came from rgb" in warns
    assert "pcd0101d.tiff: no valid depth value" in warns
    assert not any("pcd0102" in w for w in m["warnings"])
