"""scripts/perturb_sample.py: the perturbed copies and the mask jitter it scores planners on."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import tifffile
from helpers_scripts import load_script
from PIL import Image


@pytest.fixture(scope="module")
def study():
    return load_script("perturb_sample")


def _rgb(root: Path, image_id: str) -> np.ndarray:
    return np.asarray(Image.open(root / "01" / f"{image_id}r.png").convert("RGB")).astype(float)


def test_a_warm_copy_scales_the_images_and_keeps_everything_else(study, synth_root, tmp_path):
    out = study.perturb_root(synth_root, tmp_path / "warm", "warm")
    src_files = sorted(p.relative_to(synth_root) for p in synth_root.rglob("*") if p.is_file())
    assert src_files == sorted(p.relative_to(out) for p in out.rglob("*") if p.is_file())
    a, b = _rgb(synth_root, "pcd0100"), _rgb(out, "pcd0100")
    ok = (a > 20) & (a < 200)  # away from rounding and clipping
    ratio = np.median(b[ok[..., 0], 0] / a[ok[..., 0], 0]), np.median(b[ok[..., 2], 2] / a[ok[..., 2], 2])
    assert ratio == pytest.approx((1.15, 0.85), abs=0.01)
    for name in ("pcd0100d.tiff", "pcd0100cpos.txt"):
        assert (out / "01" / name).read_bytes() == (synth_root / "01" / name).read_bytes()


def test_a_depth_offset_copy_moves_the_depth_only(study, synth_root, tmp_path):
    out = study.perturb_root(synth_root, tmp_path / "doff", "doff")
    d0 = tifffile.imread(synth_root / "01" / "pcd0101d.tiff")
    d1 = tifffile.imread(out / "01" / "pcd0101d.tiff")
    assert np.allclose(d1[d0 > 0] - d0[d0 > 0], 0.05, atol=1e-5)
    assert (out / "01" / "pcd0101r.png").read_bytes() == (synth_root / "01" / "pcd0101r.png").read_bytes()


def test_jittered_masks_grow_the_planning_mask_and_restore_it(study, synth_root):
    from toolkit.cornell import CornellDataset
    from toolkit.planners import common

    scene = CornellDataset(synth_root).scene("pcd0100")
    orig = common.planner_object_mask
    mask = orig(scene)[0]
    with pytest.raises(RuntimeError), study.cv.object_masks(op="dilate"):
        grown = common.planner_object_mask(scene)[0]
        assert grown.sum() > mask.sum() and np.all(grown[mask])
        raise RuntimeError("the block fails")
    assert common.planner_object_mask is orig
    with study.cv.object_masks(op="erode"):
        shrunk = common.planner_object_mask(scene)[0]
    assert 0 < shrunk.sum() < mask.sum() and np.all(mask[shrunk])
    assert common.planner_object_mask is orig


def test_depth_noise_leaves_the_holes_as_holes(study, tmp_path):
    src = tmp_path / "src" / "01"
    src.mkdir(parents=True)
    d = np.full((4, 5), 0.7, np.float32)
    d[0, 0], d[1, 1] = 0.0, np.nan
    tifffile.imwrite(src / "pcd0100d.tiff", d)
    out = study.perturb_root(tmp_path / "src", tmp_path / "out", "doff")
    got = tifffile.imread(out / "01" / "pcd0100d.tiff")
    assert got[0, 0] == 0.0 and np.isnan(got[1, 1]) and np.allclose(got[2:], 0.75)
