"""``grasptk info ROOT [--json] [--strict] [--segment]``: what a dataset root holds and what is wrong.

Counts scenes, positive/negative rectangles, NaN rectangles dropped, empty label files and missing
optional files, and lists every malformed file (label files that do not parse, images and depth
files that do not decode, clouds with a broken header) with the reason. Exit 0 whatever it finds;
``--strict`` exits 2 when there is any problem. ``--json`` prints the JSON object to stdout.
``--segment`` also segments every scene (:func:`toolkit.segment.segmentation_summary`, defaults)
and records per scene the source, the cue used and the confidence (the agreement of two
independent cues; 0.5 when one cue decided), with a summary (scenes per cue, median confidence,
the scenes below 0.5 listed first): where the object masks, the object boxes and the 2D
planners can be trusted.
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
    parser.add_argument("--segment", action="store_true",
                        help="segment every scene: per-scene source, cue and confidence (~0.1 s a scene)")


def format_summary(info: dict) -> str:
    sizes = ", ".join(f"{k} ({v})" for k, v in info.get("image_sizes", {}).items()) or "-"
    lines = [f"layout      {info.get('layout', 'cornell')}",
             f"scenes      {info['scenes']}",
             f"images      {sizes}",
             f"positive    {info['positive']} rectangles",
             f"negative    {info['negative']} rectangles",
             f"dropped_nan {info['dropped_nan']} rectangles with NaN (not counted above)",
             f"empty_files {info['empty_files']} label files with no rectangle"]
    missing = {k: v for k, v in info["missing"].items() if v}
    lines.append("missing     " + (", ".join(f"{k}: {v}" for k, v in missing.items()) if missing else "nothing"))
    cam = info.get("camera")
    if cam is not None and "range_origin_m" in cam:  # Cornell: the model behind d.tiff
        lines.append(f"camera      {cam['source']}: fx {cam['fx']:.1f} px, range origin "
                     f"{cam['range_origin_m']} m" + (f", table RMS {1000 * cam['rms_after_m']:.1f} mm "
                     f"(nominal {1000 * cam['rms_before_m']:.1f} mm)" if "rms_after_m" in cam else ""))
    elif cam is not None:  # the dataset's own intrinsics
        lines.append(f"camera      fx {cam['fx']:.1f}, fy {cam['fy']:.1f}, cx {cam['cx']:.1f}, cy {cam['cy']:.1f} px")
    else:
        lines.append("camera      unknown (the planners assume Cornell's, datasets/CAMERA.md)")
    lines.append(f"problems    {len(info['problems'])}")
    lines += [f"  {p['file']}: {p['reason']}" for p in info["problems"]]
    if info.get("warnings"):
        lines.append(f"warnings    {len(info['warnings'])}")
        lines += [f"  {w}" for w in info["warnings"]]
    seg = info.get("segmentation")
    if seg:
        cues = ", ".join(f"{k}: {v}" for k, v in seg["cues"].items())
        lines.append(f"segmentation {seg['scenes']} scenes; cues {cues}; median confidence "
                     f"{seg['median_confidence']:.2f}; {len(seg['low_confidence'])} below 0.5")
        lines += [f"  {s['id']}: {s['cue']} confidence {s['confidence']:.2f} ({s['area_px']} px)"
                  for s in seg["low_confidence"]]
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
    from toolkit.cornell.validate import inspect_dataset
    from toolkit.data import open_dataset

    ds = open_dataset(args.root)
    info = inspect_dataset(ds, decode_images=args.decode)
    if info["camera"] is None and info["layout"] == "cornell":
        info["camera"] = camera_summary(args.root, info["problems"])  # what the 3D planners use
    if getattr(args, "segment", False):
        from toolkit.segment import segmentation_summary

        info["segmentation"] = segmentation_summary(ds)
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        print(format_summary(info))
    if args.strict and info["problems"]:
        raise UserError(f"{args.root}: {len(info['problems'])} problem(s), first: "
                        f"{info['problems'][0]['file']}: {info['problems'][0]['reason']}")
    return 0
