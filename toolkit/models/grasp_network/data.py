"""Scenes, samples and the training dataset (augmentation)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from toolkit.errors import UserError
from toolkit.models.grasp_network.config import (
    GraspNetworkConfig,
)
from toolkit.models.grasp_network.network import INPUT_CHANNELS
from toolkit.models.grasp_network.targets import make_targets
from toolkit.models.grasp_network.window import (
    InputWindow,
    base_window,
    gt_center,
    prepare_input,
)

# --------------------------------------------------------------------------------------------
# data


@dataclass
class SceneData:
    """One loaded scene: ``rgb (H, W, 3) uint8 | None``, ``depth (H, W) float32 | None``,
    ``corners (N, 4, 2)`` positive rectangles."""

    image_id: str
    rgb: np.ndarray | None
    depth: np.ndarray | None
    corners: np.ndarray

    @property
    def hw(self) -> tuple[int, int]:
        src = self.rgb if self.rgb is not None else self.depth
        return src.shape[:2]


def load_scenes(root, ids: Sequence[str], input_kind: str) -> tuple[list[SceneData], list[dict]]:
    """Load the scenes a run needs, skipping and reporting bad ones.

    Returns:
        ``(scenes, skipped)`` where ``skipped`` is ``[{"image": id, "reason": str}]``.
    """
    from toolkit.data import open_dataset

    ds = root if hasattr(root, "scene") else open_dataset(root)
    channels = INPUT_CHANNELS[input_kind]
    scenes, skipped = [], []
    for image_id in ids:
        try:
            scene = ds.scene(image_id)
            corners = np.asarray(scene.positive_corners(), dtype=np.float64)
            rgb = scene.rgb() if "r" in channels else None
            depth = scene.depth_or_derived() if "depth" in channels else None
        except UserError as exc:
            skipped.append({"image": str(image_id), "reason": str(exc)})
            continue
        if "r" in channels and rgb is None:
            skipped.append({"image": image_id, "reason": "no RGB image (r.png)"})
        elif "depth" in channels and depth is None:
            skipped.append({"image": image_id, "reason": "no depth (d.tiff) and no point cloud"})
        elif not len(corners):
            skipped.append({"image": image_id, "reason": "no positive rectangles"})
        else:
            scenes.append(SceneData(image_id, rgb, depth, corners))
    return scenes, skipped


def build_photometric(specs: Sequence[dict]):
    """An Albumentations ``Compose`` from ``[{name: ..., p: ..., **params}]``, or None if empty.

    Raises:
        UserError: unknown transform name or bad parameters.
    """
    if not specs:
        return None
    import albumentations as A

    transforms = []
    for i, spec in enumerate(specs):
        if not isinstance(spec, dict) or "name" not in spec:
            raise UserError(f"albumentations[{i}]: expected a mapping with a 'name', got {spec!r}")
        params = {k: v for k, v in spec.items() if k != "name"}
        cls = getattr(A, str(spec["name"]), None)
        if cls is None:
            raise UserError(f"albumentations[{i}]: unknown transform {spec['name']!r}")
        try:
            transforms.append(cls(**params))
        except (TypeError, ValueError) as exc:
            raise UserError(f"albumentations[{i}] ({spec['name']}): {exc}") from None
    return A.Compose(transforms)


def sample_window(scene: SceneData, cfg: GraspNetworkConfig, rng: np.random.Generator | None) -> InputWindow:
    """The scene's protocol window (crop centred on its ground truth), randomly rotated, zoomed,
    shifted and flipped when ``rng`` is given (training)."""
    win = base_window(cfg.protocol, scene.hw, cfg.crop_size, cfg.imgsz, gt_center(scene.corners))
    if rng is None:
        return win
    aug = cfg.augment
    rot = math.radians(rng.uniform(-aug.degrees, aug.degrees))
    zoom = rng.uniform(1.0 - aug.scale, 1.0 + aug.scale)
    shift = rng.uniform(-aug.translate, aug.translate, size=2) * cfg.imgsz
    flips = rng.uniform(size=2) < [aug.fliplr, aug.flipud]
    return replace(win, scale=win.scale * zoom, rotation_rad=rot, shift_x=float(shift[0]),
                   shift_y=float(shift[1]), flip_x=bool(flips[0]), flip_y=bool(flips[1]))


def make_sample(scene: SceneData, cfg: GraspNetworkConfig, rng: np.random.Generator | None,
                photometric=None) -> tuple[np.ndarray, np.ndarray]:
    """``(input (C, S, S), targets (4, S, S))`` float32 for one scene (augmented when ``rng``)."""
    win = sample_window(scene, cfg, rng)
    photo = None
    if photometric is not None and rng is not None:
        seed = int(rng.integers(0, 2**31 - 1))

        def photo(img):
            photometric.set_random_seed(seed)
            return photometric(image=img)["image"]

    x = prepare_input(scene.rgb, scene.depth, cfg.input, win, photo)
    y = make_targets(win.to_input(scene.corners), cfg.imgsz, cfg.max_width_px)
    return x, y


class GraspMapDataset:
    """Map-style dataset (for ``torch.utils.data.DataLoader``): scene ``i`` -> ``(input (C, S, S),
    targets (4, S, S))`` float32 arrays. Training samples are augmented with an rng seeded by
    ``(seed, epoch, i)``, so results do not depend on the worker count; set :attr:`epoch` before
    each pass. Plain Python, hence picklable for worker processes."""

    def __init__(self, scenes: list[SceneData], cfg: GraspNetworkConfig, train: bool) -> None:
        self.scenes = scenes
        self.cfg = cfg
        self.train = train
        self.photometric = build_photometric(cfg.augment.albumentations) if train else None
        self.epoch = 0

    def __len__(self) -> int:
        return len(self.scenes)

    def __getitem__(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        rng = np.random.default_rng([self.cfg.seed, self.epoch, i]) if self.train else None
        return make_sample(self.scenes[i], self.cfg, rng, self.photometric)


