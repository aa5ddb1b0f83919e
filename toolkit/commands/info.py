"""``grasptk info ROOT [--json] [--strict]``: what a dataset root holds and what is wrong.

Counts scenes, positive/negative rectangles, NaN rectangles dropped, empty label files and missing
optional files, and lists every malformed file (label files that do not parse, images and depth
files that do not decode, clouds with a broken header) with the reason. Exit 0 whatever it finds;
``--strict`` exits 2 when there is any problem. ``--json`` prints the JSON object to stdout.
"""

from __future__ import annotations

import argparse
import json

from toolkit.errors import UserError

HELP = "summarise a dataset root (layout, image sizes, camera, labels) and list malformed files"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("root", help="dataset root (Cornell, synthetic or own-data layout)")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    parser.add_argument("--strict", action="store_true", help="exit 2 when any problem is found")
    parser.add_argument("--no-decode", dest="decode", action="store_false",
                        help="skip decoding images and depth files (faster, finds fewer problems)")


def format_summary(info: dict) -> str:
    sizes = ", ".join(f"{k} ({v})" for k, v in info.get("image_sizes", {}).items()) or "-"
    cam = info.get("camera")
    lines = [f"layout      {info.get('layout', 'cornell')}",
             f"scenes      {info['scenes']}",
             f"images      {sizes}",
             "camera      " + (f"fx {cam['fx']:.1f}, fy {cam['fy']:.1f}, cx {cam['cx']:.1f}, cy {cam['cy']:.1f} px"
                                if cam else "unknown (planners assume Cornell's, datasets/CAMERA.md)"),
             f"positive    {info['positive']} rectangles",
             f"negative    {info['negative']} rectangles",
             f"dropped_nan {info['dropped_nan']} rectangles with NaN (not counted above)",
             f"empty_files {info['empty_files']} label files with no rectangle"]
    missing = {k: v for k, v in info["missing"].items() if v}
    lines.append("missing     " + (", ".join(f"{k}: {v}" for k, v in missing.items()) if missing else "nothing"))
    lines.append(f"problems    {len(info['problems'])}")
    lines += [f"  {p['file']}: {p['reason']}" for p in info["problems"]]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from toolkit.cornell.validate import inspect_dataset
    from toolkit.data import open_dataset

    info = inspect_dataset(open_dataset(args.root), decode_images=args.decode)
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        print(format_summary(info))
    if args.strict and info["problems"]:
        raise UserError(f"{args.root}: {len(info['problems'])} problem(s), first: "
                        f"{info['problems'][0]['file']}: {info['problems'][0]['reason']}")
    return 0
