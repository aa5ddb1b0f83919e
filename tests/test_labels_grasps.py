"""The grasp <-> OBB label rule: class choice and round trips, incl. Ultralytics' reduction."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from toolkit.geometry import Grasp2D, OrientedBox, angle_diff
from toolkit.labels.grasps import (
    GRASP_CLASS_NAMES,
    corners_to_grasp,
    grasp_to_label_line,
    grasp_to_obb,
    label_line_to_grasp,
    obb_to_grasp,
)

ANGLES = [0.0, math.pi / 4, -math.pi / 4, math.pi / 2 - 1e-9, -math.pi / 2, 0.3, -1.2,
          3 * math.pi / 4 - 1e-6, math.pi / 4 + 1e-6, math.pi / 4 - 1e-6]


def ultralytics_box(cls: int, corners: np.ndarray) -> OrientedBox:
    """What Ultralytics keeps of a label: cv2.minAreaRect -> long side w, angle in [-pi/4, 3pi/4)."""
    (cx, cy), (w, h), deg = cv2.minAreaRect(corners.astype(np.float32))
    a = math.radians(deg)
    if w < h:
        w, h, a = h, w, a + math.pi / 2
    a = (a + math.pi / 4) % math.pi - math.pi / 4
    return OrientedBox(cx, cy, w, h, a, cls)


def same_grasp(a: Grasp2D, b: Grasp2D, tol: float = 1e-3) -> bool:
    return (abs(a.x - b.x) < tol and abs(a.y - b.y) < tol and abs(a.width - b.width) < tol
            and abs(a.height - b.height) < tol and angle_diff(a.angle_rad, b.angle_rad) < 1e-4)


def test_class_names():
    assert GRASP_CLASS_NAMES == ["grasp", "grasp_short"]


@pytest.mark.parametrize("width,height,cls", [(40, 20, 0), (20, 40, 1), (30, 30, 0), (30, 29.99, 0)])
def test_class_rule(width, height, cls):
    assert grasp_to_obb(Grasp2D(100, 100, 0.2, width, height))[0] == cls


@pytest.mark.parametrize("angle", ANGLES)
@pytest.mark.parametrize("width,height", [(50, 20), (20, 50), (31, 30)])
def test_round_trip_through_minarearect(angle, width, height):
    g = Grasp2D(320.5, 240.25, angle, width, height, 0.7)
    cls, corners = grasp_to_obb(g)
    box = ultralytics_box(cls, corners)
    assert box.w >= box.h
    back = obb_to_grasp(OrientedBox(box.cx, box.cy, box.w, box.h, box.angle_rad, cls, 0.7))
    assert same_grasp(g, back, tol=1e-2)
    assert back.score == pytest.approx(0.7)


@pytest.mark.parametrize("angle", ANGLES)
def test_square_round_trip_with_own_box(angle):
    g = Grasp2D(10, 20, angle, 30, 30)
    cls, corners = grasp_to_obb(g)
    assert cls == 0
    assert same_grasp(g, corners_to_grasp(cls, corners))


def test_short_class_hand_computed():
    # box long side 40 along x, class 1 -> closing along y (short side 10), jaw 40
    g = obb_to_grasp(OrientedBox(5, 6, 40, 10, 0.0, 1))
    assert (g.x, g.y, g.width, g.height) == (5, 6, 10, 40)
    assert angle_diff(g.angle_rad, math.pi / 2) < 1e-12
    # a box given with w < h is handled: long side is h across the angle
    g2 = obb_to_grasp(OrientedBox(5, 6, 10, 40, math.pi / 2, 0))
    assert g2.width == 40 and angle_diff(g2.angle_rad, 0.0) < 1e-12


@pytest.mark.parametrize("angle", ANGLES)
def test_label_line_round_trip(angle):
    g = Grasp2D(320, 240, angle, 60, 25)
    line = grasp_to_label_line(g, 640, 480)
    assert line.split()[0] == "0"
    assert same_grasp(g, label_line_to_grasp(line, 640, 480), tol=2e-3)


def test_bad_class():
    with pytest.raises(ValueError):
        obb_to_grasp(OrientedBox(0, 0, 4, 2, 0.0, 2))
