"""Whole-dataset checks: counts, missing files and every malformed file (``grasptk info``), for
any layout of :mod:`toolkit.data` (its scenes' files are checked as Cornell's are; grasp files
in another form are read through the scene)."""

from __future__ import annotations

from toolkit.cornell.reader import (
    CornellDataset,
    read_pcd_header,
    read_rects,
    read_rgb,
)
from toolkit.errors import InputFileError

MISSING_KEYS = ("rgb", "depth", "cloud", "cpos", "cneg", "background", "z")


def _problem(err: InputFileError) -> dict:
    reason = f"line {err.line}: {err.reason}" if err.line is not None else err.reason
    return {"file": err.path, "reason": reason}


def check_depth(scene, path) -> None:
    """Decode a scene's depth image and check it can serve: the image's size, and at least one
    valid value (finite and positive; inf and 0 mark holes).

    Raises:
        InputFileError: undecodable, another size than the scene's image, or no valid value.
    """
    import numpy as np

    d = scene.depth()
    if d is None:
        return
    try:
        w, h = scene.image_size_wh if scene.files.rgb is not None else d.shape[::-1]
    except InputFileError:  # an unreadable image is its own problem
        w, h = d.shape[::-1]
    if d.shape[:2] != (h, w):
        raise InputFileError(path, f"depth is {d.shape[1]} x {d.shape[0]}, the image {w} x {h}")
    if not np.any(np.isfinite(d) & (d > 0)):
        raise InputFileError(path, "no valid depth value (every pixel is NaN, infinite or <= 0)")


def inspect_dataset(ds: CornellDataset, decode_images: bool = True) -> dict:  # any toolkit.data Dataset
    """Count a dataset's labels and list every file that does not parse or decode.

    Checks per scene: a scene without ``r.png`` is a warning (only the point-cloud planners can
    use it); ``cpos``/``cneg`` are parsed fully; ``r.png`` and the background image are decoded with OpenCV and ``d.tiff`` with
    tifffile and checked (:func:`check_depth`: the image's size, some valid value) (skipped when
    ``decode_images`` is False); for ``.txt`` point clouds only the header is checked (a full parse costs ~0.1 s per
    cloud), so a cloud truncated after a good header is not reported here. ``z.txt`` and the
    background mapping are parsed; their bad lines are problems too.

    Args:
        ds: the dataset.
        decode_images: decode images and depth files (the slow part: a few ms each).

    Returns:
        ``{"scenes": n, "positive": n, "negative": n, "dropped_nan": n, "empty_files": n,
        "missing": {"rgb", "depth", "cloud", "cpos", "cneg", "background", "z": n},
        "problems": [{"file": str, "reason": str}], "warnings": [str], "layout": str,
        "image_sizes": {"640x480": n, ...}, "camera": {"fx", ...} or None}``. ``missing[k]`` counts
        scenes without that file; ``missing["z"]`` counts scenes without an object entry
        (all scenes when there is no ``z.txt``); ``empty_files`` counts label files with no
        rectangle lines. Positive/negative counts exclude dropped NaN rectangles.
    """
    counts = {"positive": 0, "negative": 0, "dropped_nan": 0, "empty_files": 0}
    missing = dict.fromkeys(MISSING_KEYS, 0)
    problems: list[dict] = []
    notes: list[str] = []  # warnings about single scenes
    unlabelled: list[str] = []  # scenes whose grasps (in another form than cpos) hold no positive
    checked: set = set()  # backgrounds are shared by many scenes: check each file once
    objects = ds.objects  # parses z.txt; its bad lines land in ds.problems
    sizes: dict[str, int] = {}
    camera = None
    for image_id in ds.ids:
        files = ds.files(image_id)
        scene = ds.scene(image_id)
        try:
            w, h = scene.image_size_wh
            sizes[f"{w}x{h}"] = sizes.get(f"{w}x{h}", 0) + 1
        except InputFileError:
            pass  # an unreadable image is reported below
        camera = camera or scene.camera
        if files.cpos is None and files.rgb is not None:  # grasps in another form (own-data JSON)
            try:
                n_pos = len(scene.positive_corners())
                counts["positive"] += n_pos
                counts["negative"] += len(scene.negative_corners())
                if not n_pos:
                    unlabelled.append(image_id)
            except InputFileError as err:
                problems.append(_problem(err))
        for key in MISSING_KEYS[:-1]:
            missing[key] += getattr(files, key) is None
        if files.rgb is None:  # the point-cloud planners can still use it
            notes.append(f"{image_id}: no r.png image (convert and the 2D planners cannot use the scene)")
        missing["z"] += objects is None or image_id not in objects
        for kind, count_key in (("cpos", "positive"), ("cneg", "negative")):
            path = getattr(files, kind)
            if path is None:
                continue
            try:
                r = read_rects(path)
            except InputFileError as err:
                problems.append(_problem(err))
                continue
            counts[count_key] += len(r)
            counts["dropped_nan"] += r.dropped_nan
            counts["empty_files"] += r.empty
            if r.dropped_nan:
                notes.append(f"{path}: {r.dropped_nan} rectangle(s) with a NaN corner, not counted")
            if kind == "cpos" and len(r) == 0:
                notes.append(f"{path}: no positive rectangle (the scene cannot be scored)")
        checks = [(files.cloud, read_pcd_header)]
        if decode_images:
            # depth through the scene: each layout decodes its own depth format
            checks += [(files.rgb, read_rgb), (files.depth, lambda p, s=scene: check_depth(s, p)),
                       (files.background, read_rgb)]
        for path, check in checks:
            if path is None or path in checked:
                continue
            checked.add(path)
            try:
                check(path)
            except InputFileError as err:
                problems.append(_problem(err))
    if unlabelled:  # planning works on them; scoring leaves them out
        notes.append(f"{len(unlabelled)} scene(s) without a positive grasp (they cannot be scored): "
                     + ", ".join(unlabelled[:5]) + (" ..." if len(unlabelled) > 5 else ""))
    seen = set()
    for err in ds.problems:
        p = _problem(err)
        if (p["file"], p["reason"]) not in seen:
            seen.add((p["file"], p["reason"]))
            problems.append(p)
    return {"scenes": len(ds), "layout": getattr(ds, "layout", "cornell"), "image_sizes": sizes,
            "camera": camera.to_dict() if camera is not None else None, **counts, "missing": missing,
            "problems": problems, "warnings": list(dict.fromkeys([*ds.warnings, *notes]))}
