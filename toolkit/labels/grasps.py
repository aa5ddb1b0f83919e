"""The one grasp <-> oriented-box label rule, shared by training, prediction and planners.

Ultralytics stores an OBB label as four corners but reduces it with ``cv2.minAreaRect`` to
``(cx, cy, w, h, angle)`` with ``w`` the *long* side, ``angle`` in ``[-pi/4, 3pi/4)``; the vertex
order, and with it which side is the closing direction, is lost. The rule that keeps it:

* class 0 ``grasp``: the closing direction runs along the rectangle's **long** side
  (``width >= height``: opening at least the jaw size, the usual Cornell case);
* class 1 ``grasp_short``: the closing direction runs along the **short** side
  (``width < height``: a wide jaw closing over a short distance).

Training labels: :func:`grasp_to_obb` gives ``(class_id, corners)`` with corners in the grasp's
own order (p0 -> p1 along the closing direction). Inverse, for a box as Ultralytics returns it
(``w`` = long side along ``angle_rad``, ``h`` across): class 0 -> opening ``w`` along
``angle_rad``, jaw ``h``; class 1 -> opening ``h`` along ``angle_rad + pi/2``, jaw ``w``.
:func:`obb_to_grasp` does not rely on ``w >= h``: it finds the long side itself, so it also takes
boxes from any other source (our own :class:`OrientedBox`, DOTA corners).

A square grasp (``width == height``) is class 0 and its closing axis is whichever side a
detector reports: no label rule can recover an axis a square does not have; the metric's
30-degree tolerance makes either answer wrong by 90 degrees, so squares should be rare in
training data (Cornell has none).
"""

from __future__ import annotations

import math

import numpy as np

from toolkit.geometry import Grasp2D, OrientedBox, format_obb_line, parse_obb_line, wrap_angle

__all__ = [
    "GRASP_CLASS_NAMES",
    "GRASP_LONG",
    "GRASP_SHORT",
    "GRASP_AXIS_RULE",
    "grasp_class",
    "grasp_to_obb",
    "obb_to_grasp",
    "grasp_to_label_line",
    "label_line_to_grasp",
    "corners_to_grasp",
]

GRASP_CLASS_NAMES = ["grasp", "grasp_short"]
GRASP_LONG, GRASP_SHORT = 0, 1

#: The rule in one paragraph (copied into export bundles' model.json).
GRASP_AXIS_RULE = (
    "Grasp rectangles are OBB labels with two classes: class 0 'grasp' = the gripper closes along "
    "the box's long side (opening width >= jaw size), class 1 'grasp_short' = it closes along the "
    "short side. Decoding a box (w = long side along angle): class 0 -> Grasp2D(angle, width=w, "
    "height=h); class 1 -> Grasp2D(angle + pi/2, width=h, height=w). Squares keep the reported axis."
)


def grasp_class(g: Grasp2D) -> int:
    """0 (``grasp``) when the closing direction runs along the long side, else 1."""
    return GRASP_LONG if g.width >= g.height else GRASP_SHORT


def grasp_to_obb(g: Grasp2D) -> tuple[int, np.ndarray]:
    """A grasp as an OBB training label.

    Args:
        g: the grasp.

    Returns:
        ``(class_id, corners)``: class per the module rule, ``(4, 2)`` float64 pixel corners in
        the grasp's order (p0 -> p1 along the closing direction).
    """
    return grasp_class(g), g.corners()


def obb_to_grasp(box: OrientedBox) -> Grasp2D:
    """The grasp a predicted (or stored) OBB stands for, per the module rule.

    Args:
        box: centre, ``w`` along ``angle_rad``, ``h`` across; ``class_id`` 0 or 1 (any other id
            is an error); ``score`` is kept.

    Returns:
        The Grasp2D: class 0 -> opening = long side, along it; class 1 -> opening = short side.

    Raises:
        ValueError: ``class_id`` not in ``{0, 1}``.
    """
    if box.class_id not in (GRASP_LONG, GRASP_SHORT):
        raise ValueError(f"grasp OBB class must be 0 or 1, got {box.class_id}")
    if box.w >= box.h - 1e-6 * max(box.h, 1.0):  # equal sides (up to rounding): keep w's axis
        long_len, short_len, long_dir = box.w, box.h, box.angle_rad
    else:
        long_len, short_len, long_dir = box.h, box.w, box.angle_rad + math.pi / 2
    if box.class_id == GRASP_LONG:
        return Grasp2D(box.cx, box.cy, wrap_angle(long_dir), long_len, short_len, box.score)
    return Grasp2D(box.cx, box.cy, wrap_angle(long_dir + math.pi / 2), short_len, long_len, box.score)


def corners_to_grasp(class_id: int, corners_px, score: float = 0.0) -> Grasp2D:
    """Grasp from a label's class and ``(4, 2)`` corners in *any* vertex order.

    The corners are reduced to a box first (side p0->p1 as ``w``), so a label read back from a
    file, or an ``xyxyxyxy`` prediction, decodes the same way as :func:`obb_to_grasp`.
    """
    box = OrientedBox.from_corners(np.asarray(corners_px, dtype=np.float64).reshape(4, 2),
                                   class_id=int(class_id), score=score)
    return obb_to_grasp(box)


def grasp_to_label_line(g: Grasp2D, img_w: int, img_h: int) -> str:
    """One YOLO-OBB label line (normalised, clipped to the image) for a grasp."""
    cls, corners = grasp_to_obb(g)
    return format_obb_line(cls, corners, img_w, img_h)


def label_line_to_grasp(line: str, img_w: int, img_h: int) -> Grasp2D:
    """Inverse of :func:`grasp_to_label_line` (exact unless the label was clipped)."""
    cls, corners = parse_obb_line(line, img_w, img_h)
    return corners_to_grasp(cls, corners)
