"""``grasptk calibrate ROOT [--out FILE]``: recover the camera model behind Cornell's ``d.tiff``.

Fits the range origin (the robot frame's origin, where ``d.tiff``'s ranges are measured from,
in the camera frame) and the focal length by making the table flat in every scene
(:func:`toolkit.cornell.camera.estimate_calibration`), prints the table's RMS flatness before
(the nominal model of ``datasets/CAMERA.md``) and after, and writes the dataset calibration file
(default ``ROOT/cornell_camera.json``), which ``grasptk info`` reports and the point-cloud
planners use (``scene_camera: auto``). No label is used: only the depth images.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from toolkit.errors import UserError

HELP = "estimate Cornell's camera model (range origin, focal length) from flat tables"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("root", help="Cornell-layout root")
    parser.add_argument("--out", default=None,
                        help="calibration file (default ROOT/cornell_camera.json)")
    parser.add_argument("--limit", type=int, default=None, help="use only the first N scenes")
    parser.add_argument("--seed", type=int, default=0, help="seed of the table-pixel subsets")


def run(args: argparse.Namespace) -> int:
    from toolkit.cornell import CornellDataset
    from toolkit.cornell.camera import CALIBRATION_FILE, estimate_calibration, save_calibration

    ds = CornellDataset(args.root)
    ranges, skipped = [], []
    for scene in list(ds)[: args.limit]:
        try:
            depth = scene.depth()
        except UserError as exc:
            skipped.append(f"{scene.id}: {exc}")
            continue
        if depth is None:
            skipped.append(f"{scene.id}: no d.tiff")
            continue
        ranges.append(depth)
    for s in skipped:
        print(f"skipped {s}")
    if not ranges:
        raise UserError(f"{args.root}: no scene with a depth image (d.tiff) to calibrate on")
    cam = estimate_calibration(ranges, seed=args.seed)
    out = Path(args.out) if args.out else Path(args.root) / CALIBRATION_FILE
    save_calibration(out, cam)
    r = cam.report
    print(f"scenes {r['n_scenes']}, table pixels {r['n_pixels']}")
    print(f"focal length {cam.fx:.1f} px, range origin {[round(v, 4) for v in cam.range_origin_m]} m "
          "(camera frame)")
    print(f"table RMS flatness: nominal model {1000 * r['rms_before_m']:.1f} mm, "
          f"calibrated {1000 * r['rms_after_m']:.1f} mm")
    print(f"wrote {out}")
    return 0
