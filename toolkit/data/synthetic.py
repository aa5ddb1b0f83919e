"""The ``synthetic`` layout: a ``grasptk synth`` set read as Cornell, plus what only it knows.

``synth.json`` beside the scenes gives each scene's exact camera intrinsics (``camera.K``) and its
object mask (``<folder>/<id>mask.png``); depth is a range image like Cornell's ``d.tiff``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from toolkit.cornell.reader import CornellDataset, Scene
from toolkit.data import Camera
from toolkit.errors import InputFileError


class SyntheticScene(Scene):
    """A Cornell-layout scene with a known camera and mask (see the module docstring)."""

    __slots__ = ("_camera", "_mask_path")

    def __init__(self, files, object=None, camera: Camera | None = None, mask_path: Path | None = None,
                 size_wh: tuple[int, int] | None = None) -> None:
        super().__init__(files, object)
        self._camera = camera
        self._mask_path = mask_path
        self._size_wh = size_wh

    def __getstate__(self):
        return {**super().__getstate__(), "camera": self._camera, "mask_path": self._mask_path,
                "size_wh": self._size_wh}

    def input_paths(self) -> list[Path | None]:
        """The scene's files and its truth mask."""
        return [*super().input_paths(), self._mask_path]

    def input_facts(self) -> dict:
        """The object and the scene's known camera."""
        return {**super().input_facts(), "camera": None if self._camera is None else self._camera.to_dict()}

    def __setstate__(self, state) -> None:
        super().__setstate__(state)
        self._camera = state["camera"]
        self._mask_path = state["mask_path"]
        self._size_wh = state["size_wh"]

    @property
    def camera(self) -> Camera | None:
        return self._camera

    def mask(self) -> np.ndarray | None:
        """``(H, W)`` bool exact object mask, or None when the set has none for this scene."""
        if self._mask_path is None:
            return None
        import cv2

        m = cv2.imread(str(self._mask_path), cv2.IMREAD_GRAYSCALE)
        if m is None:
            raise InputFileError(self._mask_path, "missing or not a PNG image")
        return m > 0


class SyntheticDataset(CornellDataset):
    """A ``grasptk synth`` output folder (Cornell layout + ``synth.json``)."""

    layout = "synthetic"

    def __init__(self, root: str | os.PathLike) -> None:
        super().__init__(root)
        path = self.root / "synth.json"
        try:
            meta = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError, UnicodeDecodeError) as exc:
            raise InputFileError(path, f"not a readable synth.json ({type(exc).__name__})") from None
        scenes = meta.get("scenes") if isinstance(meta, dict) else None
        self._records: dict = scenes if isinstance(scenes, dict) else {}

    def scene(self, image_id) -> SyntheticScene:
        base = super().scene(image_id)
        rec = self._records.get(base.id) or {}
        cam = rec.get("camera") or {}
        camera = Camera.from_K(cam["K"]) if "K" in cam else None
        size = (int(cam["width"]), int(cam["height"])) if "width" in cam and "height" in cam else None
        mask = self.root / rec["mask"] if rec.get("mask") else None
        return SyntheticScene(base.files, base.object, camera, mask, size)
