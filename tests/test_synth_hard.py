"""The hard synthetic classes of issue 14 (tall boxes, low-contrast, straps, handles and clips): exact
truth, and the default mix left as it was."""

from __future__ import annotations

import colorsys
import json

import numpy as np
import pytest
import shapely

from toolkit.synth import SynthConfig, generate_dataset
from toolkit.synth import dataset as D
from toolkit.synth.config import DEFAULT_CATEGORIES, HARD_CATEGORIES


def _one_class(tmp_path, name: str, n: int = 1):
    cfg = SynthConfig()
    cfg.output.write_clouds = False
    cfg.objects.category_weights = {name: 1.0}
    root = generate_dataset(tmp_path / name.replace(" ", "_"), n_scenes=n, seed=5, config=cfg)
    return list(json.loads((root / "synth.json").read_text())["scenes"].values())


def test_default_mix_has_no_hard_class_and_their_draws_leave_default_objects_unchanged():
    cfg = SynthConfig()
    assert set(cfg.objects.category_weights) == set(DEFAULT_CATEGORIES)
    assert not set(HARD_CATEGORIES) & set(DEFAULT_CATEGORIES)
    # an object of a default class is drawn the same whether or not hard classes are weighted 0
    with_hard = SynthConfig()
    with_hard.objects.category_weights = {**cfg.objects.category_weights, **{k: 0.0 for k in HARD_CATEGORIES}}
    for k in range(5):
        assert D.sample_object(3, k, cfg) == D.sample_object(3, k, with_hard)


def test_tall_box_truth_is_on_its_top_face(tmp_path):
    recs = _one_class(tmp_path, "tall box", 2)
    for rec in recs:
        face = shapely.Polygon(rec["top_face"])
        sil = shapely.Polygon(rec["silhouette"]["exterior"])
        assert face.area < 0.95 * sil.area  # the sides show in perspective
        assert rec["positives"]
        for p in rec["positives"]:
            # the chord spans the top face: centre on it, opening = face chord + margins
            assert face.buffer(1.0).contains(shapely.Point(p["x"], p["y"]))
            u = np.array([np.cos(p["angle_rad"]), np.sin(p["angle_rad"])])
            c = np.array([p["x"], p["y"]])
            chord = face.intersection(shapely.LineString([c - 400 * u, c + 400 * u])).length
            full = sil.intersection(shapely.LineString([c - 400 * u, c + 400 * u])).length
            assert chord < p["width"] and chord <= full + 1e-6


@pytest.mark.parametrize("name", ["toothbrush", "white tube", "clear glass"])
def test_low_contrast_classes_are_pale(tmp_path, name):
    rec = _one_class(tmp_path, name)[0]
    _, s, v = colorsys.rgb_to_hsv(*rec["object_rgb"])
    spec = HARD_CATEGORIES[name]
    assert spec["colour_value"][0] - 1e-6 <= v <= spec["colour_value"][1] + 1e-6
    assert s <= spec["colour_saturation"][1] + 1e-6
    assert rec["positives"]


@pytest.mark.parametrize("name", ["hairbrush", "strap camera", "goggles", "clip"])
def test_handle_and_strap_classes_have_grasps_on_the_graspable_part(tmp_path, name):
    rec = _one_class(tmp_path, name)[0]
    kinds = {p["kind"] for p in rec["positives"]}
    assert kinds and kinds <= {"hairbrush": {"across_handle"}, "strap camera": {"parallel_faces"},
                               "goggles": {"across_lens"}, "clip": {"across_jaws", "across_spring"}}[name]
    sil = shapely.Polygon(rec["silhouette"]["exterior"], rec["silhouette"]["holes"])
    assert sil.convex_hull.area > 1.15 * sil.area  # not convex: the head, the strap loop


def test_goggles_truth_closes_across_the_lenses(tmp_path):
    # the strap lies flat: the truth's chords are on the raised parts, so each lens has its
    # grasp even where a jaw comes down over the strap (before, jaws had to miss the strap and
    # most scenes fell back to a searched grasp across the bridge)
    recs = _one_class(tmp_path, "goggles", 4)
    for rec in recs:
        assert rec["positives"] and {p["kind"] for p in rec["positives"]} == {"across_lens"}
        sil = shapely.Polygon(rec["silhouette"]["exterior"], rec["silhouette"]["holes"])
        assert all(sil.contains(shapely.Point(p["x"], p["y"])) for p in rec["positives"])


def test_a_clip_is_grasped_across_its_jaws_and_spring_never_across_its_levers():
    from toolkit.synth.shapes import clip

    L, share = 0.10, 0.45
    p = {"length_m": L, "width_m": 0.016, "height_m": 0.014, "lever_share": share, "lever_gap_m": 0.010}
    obj = clip(p, lambda r: 24, np.random.default_rng(0))
    part = obj.parts[0]
    base = [t for t in part.F if np.all(part.V[t, 2] < 1e-9)]  # the bottom cap's triangles
    outline = shapely.union_all([shapely.Polygon(part.V[t, :2]) for t in base])
    x_pivot = L / 2 - share * L
    # the V between the levers is open: on the axis near the lever ends there is no clip
    assert not outline.contains(shapely.Point(L / 2 - 0.002, 0.0))
    assert outline.contains(shapely.Point(-L / 4, 0.0)) and outline.convex_hull.area > 1.1 * outline.area
    assert {g.kind for g in obj.grasps} == {"across_jaws", "across_spring"}
    for g in obj.grasps:
        assert abs(g.dir[1]) == pytest.approx(1.0)  # closing across the clip (y), never along it
        assert g.point_m[0] <= x_pivot + 1e-9  # on the jaws or the spring, not on the levers
    assert obj.grasps[1].kind == "across_spring"  # second, so a scene with few grasps has it


def test_the_depth_sensor_sees_the_table_through_a_clear_glass(tmp_path):
    """``depth_through``: the image, the mask and the truth are those of the glass, but over a
    share of its pixels the depth is the table's; drawn on its own stream, so nothing else moves."""
    import cv2
    import tifffile

    def one(through):
        cfg = SynthConfig()
        cfg.output.write_clouds = False
        cfg.objects.category_weights = {"clear glass": 1.0}
        cfg.objects.categories = {"clear glass": {"depth_through": through}}
        return generate_dataset(tmp_path / f"t{through[0]}", n_scenes=1, seed=5, config=cfg) / "01"

    seen, full = one([0.6, 0.6]), one([0.0, 0.0])
    assert (seen / "pcd0100r.png").read_bytes() == (full / "pcd0100r.png").read_bytes()
    assert (seen / "pcd0100cpos.txt").read_text() == (full / "pcd0100cpos.txt").read_text()
    mask = cv2.imread(str(full / "pcd0100mask.png"), cv2.IMREAD_GRAYSCALE) > 0
    d_seen, d_full = tifffile.imread(seen / "pcd0100d.tiff"), tifffile.imread(full / "pcd0100d.tiff")
    farther = mask & (d_seen - d_full > 0.002)  # the sensor saw through to the table behind
    assert 0.4 < farther.sum() / mask.sum() < 0.8  # about the share drawn, 0.6, in 6 px blocks
    near = cv2.dilate(mask.astype(np.uint8), np.ones((21, 21), np.uint8)) > 0  # its edge's inpainted holes
    assert np.array_equal(d_seen[~near], d_full[~near])  # the rest of the scene is as it was
    assert HARD_CATEGORIES["clear glass"]["depth_through"] == [0.5, 0.8]


def test_a_set_of_an_older_format_is_made_again_not_resumed(tmp_path, monkeypatch):
    cfg = SynthConfig()
    cfg.output.write_clouds = False
    cfg.objects.category_weights = {"clear glass": 1.0}
    monkeypatch.setattr(D, "FORMAT_VERSION", D.FORMAT_VERSION - 1)
    root = generate_dataset(tmp_path / "s", n_scenes=1, seed=5, config=cfg)
    old = (root / "01" / "pcd0100d.tiff").read_bytes()
    (root / "01" / "pcd0100d.tiff").write_bytes(b"from the older format")  # a resumed scene would keep it
    monkeypatch.undo()
    generate_dataset(tmp_path / "s", n_scenes=1, seed=5, config=cfg)
    assert (root / "01" / "pcd0100d.tiff").read_bytes() == old  # rewritten
    assert json.loads((root / "synth.json").read_text())["format_version"] == D.FORMAT_VERSION
