"""The 2D planners on perturbed copies of a Cornell root: lighting, image noise, depth noise.

The real scenes beyond the Cornell sample were taken under other light, by other cameras; a
rule that holds only under the sample's light is tuned to it. This study copies a Cornell-layout
root once per perturbation (``PERTURBATIONS``: exposure, gamma, a warm or cool cast, lower
contrast, image noise and blur, depth noise, quantisation and offset), every random draw
seeded, and scores both training-free planners on each copy (top-1, full image, exact IoU, the
same scoring as ``scripts/cv_planners.py``), with the scene mask's IoU to the mask of the
unperturbed scene and the share of the truth's grasp centres inside the mask
(:func:`toolkit.benchmarks.labels.cornell_coverage`). It also scores the scenes as taken with
the segmented object mask dilated or eroded by one pixel (``MASK_JITTERS``): how far a figure
moves with the segmentation's own uncertainty. Nothing is tuned on it: it reports.

Usage::

    PYTHONPATH=. python scripts/perturb_sample.py [--cornell ROOT] [--out eval/perturb_sample.json]
        [--work DIR] [--only dark,warm]
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "scripts"))

import cv_planners as cv  # noqa: E402


def _rgb(f):
    """A float RGB transform ``f(img (H, W, 3) float32 0-255, rng)`` as an 8-bit one."""
    return lambda img, rng: np.clip(f(img.astype(np.float32), rng), 0, 255).astype(np.uint8)


def _blur(img, rng):
    import cv2

    return cv2.GaussianBlur(img, (0, 0), 1.2)


# name -> (what it is, RGB transform or None, depth (m) transform or None)
PERTURBATIONS = {
    "dark": ("exposure x 0.6", _rgb(lambda x, r: x * 0.6), None),
    "bright": ("exposure x 1.4 (the table clips)", _rgb(lambda x, r: x * 1.4), None),
    "gamma07": ("gamma 0.7", _rgb(lambda x, r: 255 * (x / 255) ** 0.7), None),
    "gamma15": ("gamma 1.5", _rgb(lambda x, r: 255 * (x / 255) ** 1.5), None),
    "warm": ("cast R x 1.15, B x 0.85", _rgb(lambda x, r: x * np.array([1.15, 1.0, 0.85], np.float32)), None),
    "cool": ("cast R x 0.85, B x 1.15", _rgb(lambda x, r: x * np.array([0.85, 1.0, 1.15], np.float32)), None),
    "lowcon": ("contrast x 0.6 about the mean", _rgb(lambda x, r: x.mean((0, 1)) + 0.6 * (x - x.mean((0, 1)))), None),
    "noise8": ("image noise sigma 8", _rgb(lambda x, r: x + r.normal(0, 8, x.shape)), None),
    "blur": ("image blur sigma 1.2 px", _rgb(_blur), None),
    "dnoise2": ("depth noise sigma 2 mm", None, lambda d, r: d + r.normal(0, 0.002, d.shape)),
    "dquant": ("depth quantised to 3 mm", None, lambda d, r: np.round(d / 0.003) * 0.003),
    "doff": ("depth offset +5 cm", None, lambda d, r: d + 0.05),
}


# the segmented object mask changed by one pixel (the segmentation's own uncertainty): every
# scene as taken, its object mask dilated or eroded by a 3 x 3 square before the planners take
# their planning mask from it (a tall object's top face is then cut from the changed mask)
MASK_JITTERS = {"mask_dil1": ("object mask dilated 1 px", "dilate"),
                "mask_ero1": ("object mask eroded 1 px", "erode")}


def perturb_root(src: Path, dst: Path, name: str) -> Path:
    """Copy the Cornell root ``src`` to ``dst`` with perturbation ``name`` applied (seeded)."""
    import tifffile
    from PIL import Image

    _, f_rgb, f_depth = PERTURBATIONS[name]
    rng = np.random.default_rng(7)
    for p in sorted(src.rglob("*")):
        if not p.is_file():
            continue
        out = dst / p.relative_to(src)
        out.parent.mkdir(parents=True, exist_ok=True)
        if f_rgb is not None and p.name.endswith("r.png"):
            Image.fromarray(f_rgb(np.asarray(Image.open(p).convert("RGB")), rng)).save(out)
        elif f_depth is not None and p.name.endswith("d.tiff"):
            d = tifffile.imread(p).astype(np.float64)
            valid = np.isfinite(d) & (d > 0)  # holes stay holes
            tifffile.imwrite(out, np.where(valid, f_depth(d, rng), d).astype(np.float32))
        else:
            shutil.copyfile(p, out)
    return dst


def scene_masks(root: Path) -> dict[str, np.ndarray]:
    """Each scene's segmented ``(H, W)`` bool mask, by id."""
    from toolkit.cornell import CornellDataset
    from toolkit.segment import segment_image_mask

    ds = CornellDataset(root)
    return {i: segment_image_mask(ds.scene(i)).mask for i in ds.ids}


def mask_ious(reference: dict[str, np.ndarray], root: Path) -> list[float]:
    """IoU of each scene's mask in ``root`` to the same scene's ``reference`` mask."""
    masks = scene_masks(root)
    return [float((m & masks[i]).sum() / max((m | masks[i]).sum(), 1)) for i, m in reference.items()]


def main(argv=None) -> int:
    from toolkit.benchmarks.labels import cornell_coverage
    from toolkit.io import atomic_write_json

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cornell", type=Path, default=REPO.parent / "shared" / "data" / "cornell-sample")
    ap.add_argument("--out", type=Path, default=REPO / "eval" / "perturb_sample.json")
    ap.add_argument("--work", type=Path, help="where the copies go (default: a temporary folder)")
    ap.add_argument("--only", help="comma-separated perturbation names")
    args = ap.parse_args(argv)
    known = [*PERTURBATIONS, *MASK_JITTERS]
    names = args.only.split(",") if args.only else known
    unknown = set(names) - set(known)
    if unknown:
        ap.error(f"unknown perturbations {sorted(unknown)}; known: {', '.join(known)}")
    rows, reference = {}, None
    with tempfile.TemporaryDirectory() as tmp:
        work = args.work or Path(tmp)
        for name in ["none", *names]:
            if name in MASK_JITTERS:
                with cv.object_masks(op=MASK_JITTERS[name][1]):
                    acc = {p: cv._acc(cv._correct(p, {}, args.cornell)) for p in ("features", "sbconvnet")}
                rows[name] = {"what": MASK_JITTERS[name][0], **{f"{p}_top1": a for p, a in acc.items()}}
                print(f"{name:9s} {rows[name]['what']:34s} features {100 * acc['features']:5.1f} %  "
                      f"sbconvnet {100 * acc['sbconvnet']:5.1f} %", flush=True)
                continue
            root = args.cornell if name == "none" else perturb_root(args.cornell, work / name, name)
            acc = {p: cv._acc(cv._correct(p, {}, root)) for p in ("features", "sbconvnet")}
            if name != "none" and reference is None:
                reference = scene_masks(args.cornell)  # the masks as taken, segmented once
            ious = [1.0] if name == "none" else mask_ious(reference, root)
            rows[name] = {"what": "as taken" if name == "none" else PERTURBATIONS[name][0],
                          **{f"{p}_top1": a for p, a in acc.items()},
                          "mask_iou_mean": float(np.mean(ious)), "masks_below_0.9": int(sum(v < 0.9 for v in ious)),
                          "grasp_centres_in_mask": cornell_coverage(root)["share"]}
            r = rows[name]
            print(f"{name:9s} {r['what']:34s} features {100 * r['features_top1']:5.1f} %  sbconvnet "
                  f"{100 * r['sbconvnet_top1']:5.1f} %  mask IoU {r['mask_iou_mean']:.3f} "
                  f"({r['masks_below_0.9']} below 0.9)  centres in mask {r['grasp_centres_in_mask']:.3f}", flush=True)
    summary = {}
    for group, members in (("inputs", PERTURBATIONS), ("masks", MASK_JITTERS)):
        done = [r for n, r in rows.items() if n in members]
        if done:
            summary[group] = {p: float(np.mean([r[f"{p}_top1"] for r in done])) for p in ("features", "sbconvnet")}
            print(f"mean over {len(done)} {group} perturbed: features {100 * summary[group]['features']:.1f} %, "
                  f"sbconvnet {100 * summary[group]['sbconvnet']:.1f} %")
    atomic_write_json(args.out, {"cornell": str(args.cornell), "protocol": "top-1, full image, exact IoU",
                                 "rows": rows, "mean_perturbed": summary})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
