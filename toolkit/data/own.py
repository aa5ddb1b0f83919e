"""The ``own`` layout: a user's own robot images with grasp rectangles.

::

    ROOT/
      grasptk-data.yaml      marks the layout (all keys optional):
                               camera: {fx: 615.0, fy: 615.0, cx: 320.0, cy: 240.0}   # pixels
                               depth_kind: z        # z (along the optical axis) | range
                               depth_scale_m: 0.001 # stored value x this = metres (default:
                                                    # 0.001 for integer images, 1 for float ones)
      rgb/<id>.png           the colour image (.png, .jpg or .jpeg), any size
      depth/<id>.png         optional depth: .png (16-bit), .tiff/.tif or .npy, same size as rgb
      grasps/<id>.txt        positive rectangles in Cornell cpos form (4 lines "x y" each, the
                             first edge along the closing direction); <id>_neg.txt: negatives
      grasps/<id>.json       or JSON: {"positive": [G, ...], "negative": [G, ...]} (a bare list
                             is positives), G = {"x", "y", "angle_rad", "width", "height"} in
                             the toolkit convention or {"corners": [[x, y] x 4]} in Cornell order
      objects.txt            optional: "<id> <object_id> <category>" per line (object-wise splits)

Image ids are the file stems (letters, digits, ``_ . -``). A scene needs its RGB image; a scene
without a grasps file has no ground truth (planning works, scoring skips it).
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import numpy as np

from toolkit.cornell.reader import ObjectInfo, Scene, SceneFiles, read_depth
from toolkit.data import Camera, id_sort_key
from toolkit.errors import InputFileError, UserError
from toolkit.geometry import Grasp2D

__all__ = ["MARKER", "OwnDataset", "OwnScene", "parse_grasps_json", "write_own_scene"]

MARKER = "grasptk-data.yaml"
RGB_SUFFIXES = (".png", ".jpg", ".jpeg")
DEPTH_SUFFIXES = (".png", ".tiff", ".tif", ".npy")
_ID_RE = re.compile(r"^[A-Za-z0-9_.\-]+$")
_EMPTY = np.zeros((0, 4, 2))


def parse_grasps_json(text: str, source: str = "<text>") -> tuple[np.ndarray, np.ndarray]:
    """``grasps/<id>.json`` -> ``(positive (N, 4, 2), negative (M, 4, 2))`` corners.

    Raises:
        InputFileError: not JSON, or a grasp without the fields, or non-finite numbers.
    """
    try:
        data = json.loads(text)
    except ValueError as exc:
        raise InputFileError(source, f"not valid JSON ({exc})") from None
    if isinstance(data, list):
        data = {"positive": data}
    if not isinstance(data, dict) or not set(data) <= {"positive", "negative"}:
        raise InputFileError(source, "expected {\"positive\": [...], \"negative\": [...]} or a list")

    def corners(items, kind: str) -> np.ndarray:
        if not isinstance(items, list):
            raise InputFileError(source, f"{kind}: expected a list of grasps")
        out = []
        for k, g in enumerate(items):
            try:
                if isinstance(g, dict) and "corners" in g:
                    c = np.asarray(g["corners"], dtype=np.float64).reshape(4, 2)
                else:
                    c = Grasp2D(*(float(g[f]) for f in ("x", "y", "angle_rad", "width", "height"))).corners()
            except (KeyError, TypeError, ValueError):
                raise InputFileError(source, f"{kind}[{k}]: needs x, y, angle_rad, width, height "
                                             "(or corners: 4 [x, y] pairs)") from None
            if not np.all(np.isfinite(c)):
                raise InputFileError(source, f"{kind}[{k}]: non-finite numbers")
            out.append(c)
        return np.asarray(out, dtype=np.float64).reshape(-1, 4, 2)

    return corners(data.get("positive", []), "positive"), corners(data.get("negative", []), "negative")


class OwnScene(Scene):
    """One scene of the own-data layout (a :class:`toolkit.cornell.reader.Scene` in its file
    handling, with the dataset's camera and depth convention)."""

    __slots__ = ("_camera", "_depth_kind", "_depth_scale_m", "_json")

    def __init__(self, files: SceneFiles, object: ObjectInfo | None, camera: Camera | None,
                 depth_kind: str, depth_scale_m: float | None, grasps_json: Path | None) -> None:
        super().__init__(files, object)
        self._camera, self._depth_kind, self._depth_scale_m, self._json = camera, depth_kind, depth_scale_m, grasps_json

    def __getstate__(self):
        return {**super().__getstate__(), "own": (self._camera, self._depth_kind, self._depth_scale_m, self._json)}

    def input_paths(self) -> list[Path | None]:
        """The scene's files and the grasps JSON file its grasps come from (when they do)."""
        return [*super().input_paths(), self._json]

    def input_facts(self) -> dict:
        """The object, and the dataset's camera and depth convention (``grasptk-data.yaml``)."""
        cam = None if self._camera is None else self._camera.to_dict()
        return {**super().input_facts(), "camera": cam, "depth_kind": self._depth_kind,
                "depth_scale_m": self._depth_scale_m}

    def positives_path(self) -> Path | None:
        """The file the positive grasps come from: the rectangle file, else the grasps JSON."""
        return self.files.cpos or self._json

    def __setstate__(self, state) -> None:
        super().__setstate__(state)
        self._camera, self._depth_kind, self._depth_scale_m, self._json = state["own"]

    @property
    def camera(self) -> Camera | None:
        return self._camera

    @property
    def depth_kind(self) -> str:
        return self._depth_kind if self.files.depth is not None else "none"

    def _corners(self, kind: str) -> np.ndarray:
        if self._json is not None:
            if kind not in self._rects:
                try:
                    text = self._json.read_text(encoding="utf-8")
                except (OSError, UnicodeDecodeError) as exc:
                    raise InputFileError(self._json, f"cannot read ({type(exc).__name__})") from None
                pos, neg = parse_grasps_json(text, str(self._json))
                self._rects["cpos"], self._rects["cneg"] = pos, neg
            return self._rects[kind]
        r = self.rects(kind)
        return _EMPTY if r is None else r.corners

    def positive_corners(self) -> np.ndarray:
        return self._corners("cpos")

    def negative_corners(self) -> np.ndarray:
        return self._corners("cneg")

    def depth(self) -> np.ndarray | None:
        """``(H, W)`` float32 metres (:attr:`depth_kind`); 0 and non-finite values become NaN."""
        path = self.files.depth
        if path is None:
            return None
        if path.suffix.lower() == ".npy":
            try:
                raw = np.load(path, allow_pickle=False)
            except (OSError, ValueError) as exc:
                raise InputFileError(path, f"not a readable .npy array ({exc})") from None
        elif path.suffix.lower() == ".png":
            import cv2

            raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
            if raw is None:
                raise InputFileError(path, "not a decodable PNG")
        else:
            raw = read_depth(path)
        raw = np.asarray(raw)
        if raw.ndim != 2 or not np.issubdtype(raw.dtype, np.number):
            raise InputFileError(path, f"depth must be a 2D numeric image, got {raw.dtype} {raw.shape}")
        w, h = self.image_size_wh
        if raw.shape != (h, w):
            raise InputFileError(path, f"depth is {raw.shape[1]}x{raw.shape[0]}, the image {w}x{h}")
        scale = self._depth_scale_m
        if scale is None:
            scale = 0.001 if np.issubdtype(raw.dtype, np.integer) else 1.0
        out = raw.astype(np.float32) * np.float32(scale)
        out[~np.isfinite(out) | (out <= 0)] = np.nan
        return out


def _index(folder: Path, suffixes: tuple[str, ...], warnings: list[str]) -> dict[str, Path]:
    out: dict[str, Path] = {}
    if not folder.is_dir():
        return out
    for p in sorted(folder.iterdir()):
        if not p.is_file() or p.suffix.lower() not in suffixes:
            continue
        if not _ID_RE.match(p.stem):
            warnings.append(f"{p}: skipped (an id may hold only letters, digits and _ . -)")
            continue
        if p.stem in out:
            warnings.append(f"{p.stem}: found twice ({out[p.stem].name} and {p.name}); using the first")
            continue
        out[p.stem] = p
    return out


class OwnDataset:
    """An own-data root (see the module docstring).

    Raises:
        UserError: a bad ``grasptk-data.yaml`` or no image under ``rgb/``.
    """

    layout = "own"

    def __init__(self, root: str | os.PathLike) -> None:
        from toolkit.config import load_yaml

        self.root = Path(root)
        self.warnings: list[str] = []
        self.problems: list[InputFileError] = []
        meta_path = self.root / MARKER
        meta = load_yaml(meta_path)
        unknown = sorted(set(meta) - {"layout", "camera", "depth_kind", "depth_scale_m"})
        if unknown:
            raise UserError(f"{meta_path}: unknown key(s) {', '.join(map(str, unknown))}; "
                            "valid: layout, camera, depth_kind, depth_scale_m")
        if meta.get("layout", "own") != "own":
            raise UserError(f"{meta_path}: layout must be 'own', got {meta.get('layout')!r}")
        self.camera = self._camera(meta.get("camera"), meta_path)
        self.depth_kind = str(meta.get("depth_kind", "z"))
        if self.depth_kind not in ("z", "range"):
            raise UserError(f"{meta_path}: depth_kind must be 'z' or 'range', got {self.depth_kind!r}")
        scale = meta.get("depth_scale_m")
        if scale is not None and (isinstance(scale, bool) or not isinstance(scale, (int, float))
                                  or not np.isfinite(scale) or scale <= 0):
            raise UserError(f"{meta_path}: depth_scale_m must be a positive number, got {scale!r}")
        self.depth_scale_m = None if scale is None else float(scale)
        self._rgb = _index(self.root / "rgb", RGB_SUFFIXES, self.warnings)
        if not self._rgb:
            raise UserError(f"{self.root}: no images in {self.root / 'rgb'} (expected <id>.png or .jpg)")
        self._depth = _index(self.root / "depth", DEPTH_SUFFIXES, self.warnings)
        grasps = self.root / "grasps"
        self._txt = _index(grasps, (".txt",), self.warnings)
        self._json = _index(grasps, (".json",), self.warnings)
        self.ids: list[str] = sorted(self._rgb, key=id_sort_key)
        self._objects: dict[str, ObjectInfo] | None = None
        self.z_path = self.root / "objects.txt" if (self.root / "objects.txt").is_file() else None

    @staticmethod
    def _camera(value, where: Path) -> Camera | None:
        if value is None:
            return None
        try:
            return Camera(*(float(value[k]) for k in ("fx", "fy", "cx", "cy")))
        except (KeyError, TypeError, ValueError) as exc:
            raise UserError(f"{where}: camera needs finite fx, fy, cx, cy in pixels ({exc})") from None

    def __len__(self) -> int:
        return len(self.ids)

    def __contains__(self, image_id) -> bool:
        return str(image_id) in self._rgb

    def __iter__(self):
        return (self.scene(i) for i in self.ids)

    def __repr__(self) -> str:
        return f"OwnDataset({str(self.root)!r}, {len(self)} scenes)"

    @property
    def objects(self) -> dict[str, ObjectInfo] | None:
        """``{id: ObjectInfo}`` from ``objects.txt`` (bad lines go to :attr:`problems`), or None."""
        if self.z_path is None:
            return None
        if self._objects is None:
            self._objects = {}
            for lineno, raw in enumerate(self.z_path.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
                f = raw.split()
                if not f:
                    continue
                try:
                    info = ObjectInfo(int(f[1]), f[2])
                except (IndexError, ValueError):
                    self.problems.append(InputFileError(self.z_path, "expected '<id> <object_id> <category>'", line=lineno))
                    continue
                if f[0] in self._rgb:
                    self._objects.setdefault(f[0], info)
        return self._objects

    def files(self, image_id) -> SceneFiles:
        key = str(image_id)
        if key not in self._rgb:
            raise UserError(f"{self.root}: no scene {image_id!r}")
        neg = self._txt.get(f"{key}_neg")
        return SceneFiles(id=key, rgb=self._rgb[key], depth=self._depth.get(key),
                          cpos=self._txt.get(key), cneg=neg)

    def scene(self, image_id) -> OwnScene:
        files = self.files(image_id)
        objects = self.objects
        obj = None if objects is None else objects.get(files.id)
        grasps_json = self._json.get(files.id) if files.cpos is None else None
        return OwnScene(files, obj, self.camera, self.depth_kind, self.depth_scale_m, grasps_json)


def write_own_scene(root: str | os.PathLike, image_id: str, rgb: np.ndarray, positives: np.ndarray,
                    depth_m: np.ndarray | None = None) -> None:
    """Write one scene in the own-data layout (RGB PNG, grasps JSON, optional 16-bit mm depth).

    Args:
        root: the dataset folder (``grasptk-data.yaml`` is written by the caller).
        image_id: the scene id (file stem).
        rgb: ``(H, W, 3)`` uint8 RGB.
        positives: ``(N, 4, 2)`` corners in Cornell order.
        depth_m: ``(H, W)`` metres, stored as 16-bit millimetres.
    """
    from toolkit.io import atomic_write_image, atomic_write_text

    root = Path(root)
    atomic_write_image(root / "rgb" / f"{image_id}.png", np.ascontiguousarray(rgb[:, :, ::-1]))
    grasps = [{"corners": np.asarray(c, dtype=float).round(3).tolist()} for c in np.asarray(positives).reshape(-1, 4, 2)]
    atomic_write_text(root / "grasps" / f"{image_id}.json", json.dumps({"positive": grasps}) + "\n")
    if depth_m is not None:
        mm = np.nan_to_num(np.asarray(depth_m, dtype=np.float64) * 1000.0, nan=0.0)
        atomic_write_image(root / "depth" / f"{image_id}.png", np.clip(np.round(mm), 0, 65535).astype(np.uint16))

