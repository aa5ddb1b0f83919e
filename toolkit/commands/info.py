"""``grasptk info ROOT [--json] [--strict]``: what a Cornell-layout root holds and what is wrong.

Counts scenes, positive/negative rectangles, NaN rectangles dropped, empty label files and missing
optional files, and lists every malformed file (label files that do not parse, images and depth
files that do not decode, clouds with a broken header) with the reason. Exit 0 whatever it finds;
``--strict`` exits 2 when there is any problem. ``--json`` prints the JSON object to stdout.
"""

from __future__ import annotations

import argparse
import json

from toolkit.errors import UserError

HELP = "summarise a Cornell-layout root and list malformed files"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("root", help="Cornell-layout root (folders 01..10 or flat)")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    parser.add_argument("--strict", action="store_true", help="exit 2 when any problem is found")
    parser.add_argument("--no-decode", dest="decode", action="store_false",
                        help="skip decoding images and depth files (faster, finds fewer problems)")


def format_summary(info: dict) -> str:
    lines = [f"scenes      {info['scenes']}",
             f"positive    {info['positive']} rectangles",
             f"negative    {info['negative']} rectangles",
             f"dropped_nan {info['dropped_nan']} rectangles with NaN (not counted above)",
             f"empty_files {info['empty_files']} label files with no rectangle"]
    missing = {k: v for k, v in info["missing"].items() if v}
    lines.append("missing     " + (", ".join(f"{k}: {v}" for k, v in missing.items()) if missing else "nothing"))
    cam = info.get("camera")
    if cam is not None:
        lines.append(f"camera      {cam['source']}: fx {cam['fx']:.1f} px, range origin "
                     f"{cam['range_origin_m']} m" + (f", table RMS {1000 * cam['rms_after_m']:.1f} mm "
                     f"(nominal {1000 * cam['rms_before_m']:.1f} mm)" if "rms_after_m" in cam else ""))
    lines.append(f"problems    {len(info['problems'])}")
    lines += [f"  {p['file']}: {p['reason']}" for p in info["problems"]]
    return "\n".join(lines)


def camera_summary(root, problems: list) -> dict:
    """The Cornell camera the point-cloud planners will use for ``root`` (its calibration file,
    else the nominal model); a broken calibration file is listed as a problem."""
    from toolkit.cornell.camera import NOMINAL, camera_for
    from toolkit.errors import InputFileError

    try:
        cam = camera_for(root)
    except InputFileError as exc:
        problems.append({"file": exc.path, "reason": exc.reason})
        cam = NOMINAL
    out = {"source": cam.source, "fx": cam.fx, "fy": cam.fy, "cx": cam.cx, "cy": cam.cy,
           "range_origin_m": [round(float(v), 4) for v in cam.range_origin_m]}
    for key in ("rms_before_m", "rms_after_m", "n_scenes"):
        if key in cam.report:
            out[key] = cam.report[key]
    return out


def run(args: argparse.Namespace) -> int:
    from toolkit.cornell import CornellDataset
    from toolkit.cornell.validate import inspect_dataset

    info = inspect_dataset(CornellDataset(args.root), decode_images=args.decode)
    info["camera"] = camera_summary(args.root, info["problems"])
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        print(format_summary(info))
    if args.strict and info["problems"]:
        raise UserError(f"{args.root}: {len(info['problems'])} problem(s), first: "
                        f"{info['problems'][0]['file']}: {info['problems'][0]['reason']}")
    return 0
