"""Input windows (original pixels <-> network-input pixels) and input preprocessing.

Two preprocessing profiles (``preprocess`` in a run's config and ``model.json``):

* ``toolkit`` (:func:`prepare_input`): the window is resampled (bilinear ``cv2.warpAffine``, any
  scale/rotation); RGB ``/255`` minus its mean over the window's valid pixels; depth (metres,
  NaN = hole) minus its mean over valid pixels, clipped to ``[-1, 1]``; padding and holes 0.
* ``reference`` (:func:`reference_input`, the published GR-ConvNet evaluation as measured): an
  axis-aligned ``S`` px crop, no resize. Crop placement: centre = mean of all ground-truth
  corners rounded half to even, truncated to integers; ``left = clamp(col - S/2, 0, W - S)``,
  ``top = clamp(row - S/2, 0, H - S)`` (:func:`toolkit.metrics.reference_crop_centre`,
  :func:`toolkit.metrics.crop_origins`). Depth: the crop minus its own float32 mean, clipped to
  ``[-1, 1]`` (depth holes, NaN or 0, are first filled as the reference's ``d.tiff`` generation
  does: OpenCV Navier-Stokes inpainting, radius 1); RGB: uint8 RGB ``/ 255`` minus one mean over
  all pixels and channels of the crop. Channels ``[depth, R, G, B]``, float32.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from toolkit.errors import UserError
from toolkit.geometry import Grasp2D
from toolkit.models.grasp_network.network import INPUT_CHANNELS

# --------------------------------------------------------------------------------------------
# input window: original pixels <-> network-input pixels


@dataclass(frozen=True)
class InputWindow:
    """Affine map ``p_in = s R(rot) F (p - centre) + imgsz/2 + shift`` from original pixels to
    input pixels (both with the origin at the top-left pixel corner; ``F`` mirrors x and/or y).

    Attributes:
        center_x, center_y: original-pixel point that lands at the input centre (before shift).
        scale: input px per original px.
        imgsz: input side.
        rotation_rad: rotation (pixel frame, positive = clockwise on screen).
        shift_x, shift_y: input-pixel translation.
        flip_x, flip_y: mirror about the vertical / horizontal axis through the centre.
    """

    center_x: float
    center_y: float
    scale: float
    imgsz: int
    rotation_rad: float = 0.0
    shift_x: float = 0.0
    shift_y: float = 0.0
    flip_x: bool = False
    flip_y: bool = False

    def matrix(self) -> np.ndarray:
        """``(2, 3)`` ``[A | b]`` with ``p_in = A p + b``."""
        c, s = math.cos(self.rotation_rad), math.sin(self.rotation_rad)
        flip = np.diag([-1.0 if self.flip_x else 1.0, -1.0 if self.flip_y else 1.0])
        a = self.scale * np.array([[c, -s], [s, c]]) @ flip
        b = np.array([self.imgsz / 2 + self.shift_x, self.imgsz / 2 + self.shift_y]) - a @ [self.center_x,
                                                                                            self.center_y]
        return np.column_stack([a, b])

    def to_input(self, points_xy) -> np.ndarray:
        """``(..., 2)`` original pixels -> input pixels."""
        m = self.matrix()
        p = np.asarray(points_xy, dtype=np.float64)
        return p @ m[:, :2].T + m[:, 2]

    def to_original(self, points_xy) -> np.ndarray:
        """``(..., 2)`` input pixels -> original pixels."""
        m = self.matrix()
        p = np.asarray(points_xy, dtype=np.float64)
        return (p - m[:, 2]) @ np.linalg.inv(m[:, :2]).T

    def cv2_matrix(self) -> np.ndarray:
        """The map for ``cv2.warpAffine``, whose pixel centres sit at integer coordinates."""
        m = self.matrix()
        a, b = m[:, :2], m[:, 2]
        return np.column_stack([a, b + a @ [0.5, 0.5] - 0.5])

    def grasp_to_original(self, grasp: Grasp2D) -> Grasp2D:
        """A grasp in input pixels -> original pixels (score kept; the map is a similarity, so
        lengths divide by ``scale`` and the closing direction maps through the inverse)."""
        m = self.matrix()
        x, y = self.to_original([grasp.x, grasp.y])
        d = np.linalg.solve(m[:, :2], [math.cos(grasp.angle_rad), math.sin(grasp.angle_rad)])
        k = float(np.hypot(*d))
        return Grasp2D(float(x), float(y), math.atan2(d[1], d[0]), grasp.width * k, grasp.height * k, grasp.score)


def crop_window(center_xy, image_hw: tuple[int, int], crop_size: int, imgsz: int) -> InputWindow:
    """The reference crop: ``crop_size`` px centred on ``center_xy`` and clamped inside the image
    (the window :func:`toolkit.metrics.crop_origins` uses), resized to ``imgsz``."""
    from toolkit.metrics import MetricConfig, crop_origins

    h, w = image_hw
    mc = MetricConfig(protocol="crop", crop_size_px=crop_size, image_width_px=w, image_height_px=h)
    x0, y0 = crop_origins(np.asarray(center_xy, dtype=np.float64).reshape(1, 2), mc)[0]
    return InputWindow(x0 + crop_size / 2, y0 + crop_size / 2, imgsz / crop_size, imgsz)


def full_window(image_hw: tuple[int, int], imgsz: int) -> InputWindow:
    """The whole image, scaled by ``imgsz / max(H, W)`` and centred (letterbox)."""
    h, w = image_hw
    return InputWindow(w / 2, h / 2, imgsz / max(h, w), imgsz)


def base_window(protocol: str, image_hw: tuple[int, int], crop_size: int, imgsz: int,
                center_xy=None) -> InputWindow:
    """The protocol's window; ``center_xy`` (crop only) defaults to the image centre."""
    if protocol == "full":
        return full_window(image_hw, imgsz)
    if center_xy is None:
        center_xy = (image_hw[1] / 2, image_hw[0] / 2)
    return crop_window(center_xy, image_hw, crop_size, imgsz)


def gt_center(corners: np.ndarray) -> np.ndarray:
    """The reference crop centre ``(2,)`` ``(x, y)`` of ground-truth corners ``(N, 4, 2)``
    (:func:`toolkit.metrics.reference_crop_centre`)."""
    from toolkit.metrics import reference_crop_centre

    return reference_crop_centre(corners)


# --------------------------------------------------------------------------------------------
# preprocessing


def warp_window(image: np.ndarray, window: InputWindow, nearest: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Sample an image into the window (bilinear; zero outside).

    Args:
        image: ``(H, W)`` or ``(H, W, 3)``.
        window: the map.
        nearest: nearest-neighbour sampling instead of bilinear.

    Returns:
        ``(warped (S, S[, 3]) same dtype, inside (S, S) bool)``.
    """
    import cv2

    s = window.imgsz
    m = window.cv2_matrix()
    flags = cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR
    warped = cv2.warpAffine(image, m, (s, s), flags=flags, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    return warped, window_inside(image.shape[:2], window)


def window_inside(image_hw: tuple[int, int], window: InputWindow) -> np.ndarray:
    """``(S, S)`` bool: input pixels whose centre samples the image (False in padding)."""
    import cv2

    s = window.imgsz
    ones = np.ones(image_hw, dtype=np.uint8)
    return cv2.warpAffine(ones, window.cv2_matrix(), (s, s), flags=cv2.INTER_NEAREST,
                          borderMode=cv2.BORDER_CONSTANT, borderValue=0).astype(bool)


def normalise_rgb(rgb_window: np.ndarray, inside: np.ndarray) -> np.ndarray:
    """``(S, S, 3)`` uint8 -> ``(3, S, S)`` float32: ``/255`` minus the mean over ``inside``; 0 outside."""
    x = rgb_window.astype(np.float32) / np.float32(255.0)
    if inside.any():
        x = x - x[inside].mean()
    x[~inside] = 0.0
    return np.ascontiguousarray(x.transpose(2, 0, 1))


def normalise_depth(depth_window: np.ndarray, inside: np.ndarray) -> np.ndarray:
    """``(S, S)`` metres (NaN holes) -> ``(1, S, S)`` float32: minus the valid mean, clipped to
    ``[-1, 1]``; holes and outside 0."""
    d = depth_window.astype(np.float32)
    valid = inside & np.isfinite(d)
    out = np.zeros_like(d)
    if valid.any():
        out[valid] = np.clip(d[valid] - d[valid].mean(), -1.0, 1.0)
    return out[None]


def prepare_input(rgb: np.ndarray | None, depth: np.ndarray | None, input_kind: str, window: InputWindow,
                  photometric=None) -> np.ndarray:
    """The network input for one scene.

    Args:
        rgb: ``(H, W, 3)`` uint8 RGB (needed for ``rgb``/``rgbd``).
        depth: ``(H, W)`` float32 metres, NaN = hole (needed for ``depth``/``rgbd``).
        input_kind: ``rgb``, ``depth`` or ``rgbd``.
        window: the input window.
        photometric: optional callable ``(S, S, 3) uint8 -> uint8`` applied to the RGB window
            (training augmentation).

    Returns:
        ``(C, S, S)`` float32, channels as :data:`toolkit.models.grasp_network.network.INPUT_CHANNELS`.

    Raises:
        UserError: a needed modality is missing.
    """
    channels = INPUT_CHANNELS[input_kind]
    parts = []
    if "depth" in channels:
        if depth is None:
            raise UserError(f"the grasp network's input is {input_kind!r}: it needs a depth image")
        d = np.asarray(depth, dtype=np.float32)
        d_win, inside = warp_window(np.where(np.isfinite(d), d, np.nan).astype(np.float32), window, nearest=False)
        parts.append(normalise_depth(d_win, inside))
    if "r" in channels:
        if rgb is None:
            raise UserError(f"the grasp network's input is {input_kind!r}: it needs an RGB image")
        rgb_win, inside = warp_window(np.ascontiguousarray(rgb, dtype=np.uint8), window)
        if photometric is not None:
            rgb_win = photometric(rgb_win)
        parts.append(normalise_rgb(rgb_win, inside))
    return np.concatenate(parts, axis=0)




# --------------------------------------------------------------------------------------------
# reference preprocessing


def inpaint_depth_holes(depth: np.ndarray) -> np.ndarray:
    """Fill depth holes (NaN, inf or 0) as the reference's ``d.tiff`` generation: a 1 px reflected
    border, values scaled by the largest magnitude, OpenCV Navier-Stokes inpainting with radius 1,
    scaled back. An image without holes is returned unchanged.

    Args:
        depth: ``(H, W)`` metres.

    Returns:
        ``(H, W)`` float32.
    """
    import cv2

    d = np.asarray(depth, dtype=np.float32)
    holes = ~np.isfinite(d) | (d == 0)
    if not holes.any():
        return d
    d = np.where(holes, 0.0, d).astype(np.float32)
    padded = cv2.copyMakeBorder(d, 1, 1, 1, 1, cv2.BORDER_DEFAULT)
    mask = (padded == 0).astype(np.uint8)
    scale = float(np.abs(padded).max()) or 1.0
    filled = cv2.inpaint((padded / scale).astype(np.float32), mask, 1, cv2.INPAINT_NS)
    return (filled[1:-1, 1:-1] * scale).astype(np.float32)


def reference_input(rgb: np.ndarray | None, depth: np.ndarray | None, input_kind: str,
                    window: InputWindow) -> np.ndarray:
    """The reference preprocessing (module docstring) of one scene.

    Args:
        rgb: ``(H, W, 3)`` uint8 RGB (needed for ``rgb``/``rgbd``).
        depth: ``(H, W)`` metres (needed for ``depth``/``rgbd``).
        input_kind: ``rgb``, ``depth`` or ``rgbd``.
        window: an axis-aligned crop at scale 1 with an integer origin inside the image
            (:func:`crop_window` with ``crop_size == imgsz``).

    Returns:
        ``(C, S, S)`` float32.

    Raises:
        UserError: a missing modality, or a window that is not such a crop.
    """
    s = window.imgsz
    left, top = window.center_x - s / 2, window.center_y - s / 2
    src = rgb if rgb is not None else depth
    h, w = np.shape(src)[:2] if src is not None else (0, 0)
    if (window.scale != 1.0 or window.rotation_rad or window.shift_x or window.shift_y or window.flip_x
            or window.flip_y or left != int(left) or top != int(top) or left < 0 or top < 0
            or left + s > w or top + s > h):
        raise UserError(f"preprocess: reference needs an unscaled {s} px crop inside the image "
                        f"(image {w}x{h}, crop origin {left}, {top})")
    rows, cols = slice(int(top), int(top) + s), slice(int(left), int(left) + s)
    channels = INPUT_CHANNELS[input_kind]
    parts = []
    if "depth" in channels:
        if depth is None:
            raise UserError(f"the grasp network's input is {input_kind!r}: it needs a depth image")
        d = inpaint_depth_holes(depth)[rows, cols]
        parts.append(np.clip(d - d.mean(), -1.0, 1.0).astype(np.float32)[None])
    if "r" in channels:
        if rgb is None:
            raise UserError(f"the grasp network's input is {input_kind!r}: it needs an RGB image")
        x = np.asarray(rgb, dtype=np.uint8)[rows, cols].astype(np.float32) / 255.0
        x -= x.mean()
        parts.append(np.ascontiguousarray(x.transpose(2, 0, 1)))
    return np.concatenate(parts, axis=0)
