"""The dataset boundary: every command reads scenes through :func:`open_dataset`.

A dataset is a root folder in one of the registered layouts (:data:`LAYOUTS`, tried in order):

- ``own``: the documented layout for a user's own robot images (:mod:`toolkit.data.own`): a
  ``grasptk-data.yaml`` marker with the camera and depth convention, ``rgb/``, optional
  ``depth/``, grasp rectangles in Cornell ``cpos`` form or JSON in ``grasps/``.
- ``synthetic``: a set written by ``grasptk synth`` (Cornell layout plus ``synth.json``), which
  adds each scene's exact camera intrinsics and object mask (:mod:`toolkit.data.synthetic`).
- ``cornell``: the Cornell Grasping Dataset layout (:mod:`toolkit.cornell`).

Whatever the layout, a dataset answers the :class:`Dataset` protocol and its scenes the
:class:`Scene` protocol: image size, camera intrinsics (or None when unknown), the depth kind
(``"z"``: distance along the optical axis, ``"range"``: distance from the range origin, as Cornell's
``d.tiff``; ``"none"``), RGB, depth, the object mask where known, and the grasp rectangles. No
image size is assumed anywhere outside a layout's reader: the scene says it.

    from toolkit.data import open_dataset
    ds = open_dataset("data/cornell")           # or a synthetic set, or an own-data root
    scene = ds.scene(ds.ids[0])
    scene.image_size_wh, scene.camera, scene.depth_kind, scene.positive_corners()
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from toolkit.errors import UserError

__all__ = ["ASSUMED_FOCAL_PX_AT_640", "DEPTH_KINDS", "LAYOUTS", "Camera", "Dataset", "Scene", "detect_layout",
           "id_sort_key", "open_dataset", "register_layout", "scene_camera"]

#: what a depth image's values measure (metres): along the optical axis, from the range origin
DEPTH_KINDS = ("z", "range", "none")


@dataclass(frozen=True)
class Camera:
    """Pinhole intrinsics in pixels (x right, y down, origin at the top-left pixel corner)."""

    fx: float
    fy: float
    cx: float
    cy: float

    def __post_init__(self) -> None:
        vals = (self.fx, self.fy, self.cx, self.cy)
        if not all(np.isfinite(v) for v in vals) or self.fx <= 0 or self.fy <= 0:
            raise ValueError(f"camera intrinsics must be finite with fx, fy > 0, got {vals}")

    @property
    def K(self) -> np.ndarray:
        """``(3, 3)`` float64 intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @classmethod
    def from_K(cls, K) -> Camera:
        k = np.asarray(K, dtype=np.float64).reshape(3, 3)
        return cls(float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2]))

    def to_dict(self) -> dict[str, float]:
        return {"fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy}


#: Cornell's camera as assumed where a dataset gives none (``datasets/CAMERA.md``): the Kinect v1
#: depth camera's nominal focal length at 640 x 480 px, the principal point at the image centre
ASSUMED_FOCAL_PX_AT_640 = 580.0


def assumed_camera(size_wh: tuple[int, int]) -> Camera:
    """The assumed camera for an image of ``size_wh``: Cornell's field of view at that size."""
    w, h = size_wh
    f = ASSUMED_FOCAL_PX_AT_640 * w / 640.0
    return Camera(f, f, w / 2.0, h / 2.0)


def scene_camera(scene, size_wh: tuple[int, int] | None = None) -> tuple[Camera, str]:
    """``(camera, source)``: the scene's own intrinsics, else :func:`assumed_camera` at its size
    (``size_wh`` when given, else the scene's); ``source`` is ``"scene"`` or ``"assumed"``. Every
    planner that needs a focal length asks here."""
    cam = getattr(scene, "camera", None)
    if cam is not None:
        return cam, "scene"
    return assumed_camera(size_wh or scene.image_size_wh), "assumed"


@runtime_checkable
class Scene(Protocol):
    """One scene (image) of a dataset. Loaders read their file on call."""

    @property
    def id(self) -> str: ...

    @property
    def image_size_wh(self) -> tuple[int, int]:
        """``(width, height)`` in pixels."""
        ...

    @property
    def camera(self) -> Camera | None:
        """The intrinsics, or None when the layout does not know them."""
        ...

    @property
    def depth_kind(self) -> str:
        """One of :data:`DEPTH_KINDS`."""
        ...

    def rgb(self) -> np.ndarray | None:
        """``(H, W, 3)`` uint8 RGB, or None."""
        ...

    def depth(self) -> np.ndarray | None:
        """``(H, W)`` float32 metres (:attr:`depth_kind`), or None."""
        ...

    def mask(self) -> np.ndarray | None:
        """``(H, W)`` bool object mask where the layout knows it (synthetic truth), else None."""
        ...

    def positive_corners(self) -> np.ndarray:
        """``(N, 4, 2)`` float64 graspable rectangles (first edge along the closing direction)."""
        ...

    def negative_corners(self) -> np.ndarray:
        """``(M, 4, 2)`` float64 non-graspable rectangles."""
        ...


@runtime_checkable
class Dataset(Protocol):
    """An indexed root: ``ids`` in order, ``scene(id)``, object ids where known."""

    root: Path
    ids: list[str]
    layout: str
    warnings: list[str]

    def scene(self, image_id) -> Scene: ...

    def __len__(self) -> int: ...

    def __contains__(self, image_id) -> bool: ...

    def __iter__(self) -> Iterator[Scene]: ...

    @property
    def objects(self) -> dict[str, Any] | None:
        """``{image_id: ObjectInfo}`` (object id and category) where known, else None."""
        ...


_NUM_RE = re.compile(r"(\d+)")


def id_sort_key(image_id: str) -> tuple:
    """Natural sort key: ``pcd0100 < pcd0999 < pcd1000``, ``img2 < img10``."""
    return tuple(int(t) if t.isdigit() else t for t in _NUM_RE.split(str(image_id)))


# --------------------------------------------------------------------------------------------
# layouts


@dataclass(frozen=True)
class Layout:
    """A registered dataset layout: ``detect(root) -> bool`` and ``open(root) -> Dataset``."""

    name: str
    detect: Callable[[Path], bool]
    open: Callable[[Path], Any]
    description: str = ""


LAYOUTS: dict[str, Layout] = {}


def register_layout(layout: Layout) -> None:
    """Add a layout; layouts are tried in registration order (the first whose detect says yes)."""
    LAYOUTS[layout.name] = layout


def _own_detect(root: Path) -> bool:
    from toolkit.data.own import MARKER

    return (root / MARKER).is_file()


def _own_open(root: Path):
    from toolkit.data.own import OwnDataset

    return OwnDataset(root)


def _synth_detect(root: Path) -> bool:
    return (root / "synth.json").is_file()


def _synth_open(root: Path):
    from toolkit.data.synthetic import SyntheticDataset

    return SyntheticDataset(root)


def _cornell_detect(root: Path) -> bool:
    return True  # the fallback: the Cornell reader says what is missing


def _cornell_open(root: Path):
    from toolkit.cornell.reader import CornellDataset

    return CornellDataset(root)


register_layout(Layout("own", _own_detect, _own_open, "own robot images (grasptk-data.yaml, rgb/, grasps/)"))
register_layout(Layout("synthetic", _synth_detect, _synth_open, "grasptk synth output (Cornell layout + synth.json)"))
register_layout(Layout("cornell", _cornell_detect, _cornell_open, "Cornell Grasping Dataset (pcdXXXX files)"))


def detect_layout(root: str | os.PathLike) -> str:
    """The name of the first registered layout that recognises ``root``.

    Raises:
        UserError: ``root`` does not exist or is not a folder.
    """
    p = Path(root)
    if not p.exists():
        raise UserError(f"{p}: dataset root does not exist")
    if not p.is_dir():
        raise UserError(f"{p}: dataset root is not a folder")
    return next(name for name, lay in LAYOUTS.items() if lay.detect(p))


_OPEN: dict[tuple[str, str | None], Any] = {}


def open_dataset(root: str | os.PathLike, layout: str | None = None, cache: bool = False):
    """Open ``root`` in ``layout`` (default: detected, see :data:`LAYOUTS`).

    Args:
        root: the dataset folder.
        layout: a registered layout name, or None to detect it.
        cache: reuse one opened dataset per (root, layout) in this process (worker processes
            planning many scenes of one root).

    Raises:
        UserError: unknown layout, a missing root, or a root the layout cannot read.
    """
    key = (str(Path(root).resolve()), layout)
    if cache and key in _OPEN:
        return _OPEN[key]
    if layout is not None and layout not in LAYOUTS:
        raise UserError(f"unknown dataset layout {layout!r}; valid: {', '.join(LAYOUTS)}")
    name = layout or detect_layout(root)
    ds = LAYOUTS[name].open(Path(root))
    if cache:
        _OPEN[key] = ds
    return ds


DATA_HELP = ("dataset root: the Cornell layout, a grasptk synth set or the own-data layout, "
             "detected from the root (--cornell is an alias)")


def add_data_args(parser, required: bool = True, dest: str = "cornell") -> None:
    """``--data ROOT`` (alias ``--cornell``) for a command that reads scenes."""
    parser.add_argument("--data", "--cornell", dest=dest, metavar="ROOT", required=required, help=DATA_HELP)
