"""The installed environment: one OpenCV wheel (headless), cv2/open3d/ultralytics import, CLI entry point."""

from __future__ import annotations

import importlib.metadata as md
import os
import shutil
import subprocess
import sys

import pytest


def installed(name: str) -> bool:
    try:
        md.distribution(name)
        return True
    except md.PackageNotFoundError:
        return False


def test_only_headless_opencv_is_installed():
    assert installed("opencv-python-headless")
    clashing = [n for n in ("opencv-python", "opencv-contrib-python") if installed(n)]
    assert not clashing, f"GUI OpenCV wheel installed beside the headless one: {clashing}"
    import cv2

    img = cv2.imdecode(cv2.imencode(".png", __import__("numpy").zeros((4, 4, 3), "uint8"))[1], cv2.IMREAD_COLOR)
    assert img.shape == (4, 4, 3)


def test_ultralytics_pinned_release_imports_offline():
    assert md.version("ultralytics-opencv-headless") == "8.4.190"
    env = {**os.environ, "YOLO_OFFLINE": "1", "YOLO_AUTOINSTALL": "false"}
    code = "import cv2, ultralytics; print(ultralytics.__version__)"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().endswith("8.4.190")


def test_open3d_loads():
    o3d = pytest.importorskip("open3d", reason="open3d cannot load (libusb-1.0-0 missing?)")
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]))
    assert len(pcd.points) == 2


def test_console_script_help_is_fast_and_lists_commands():
    exe = shutil.which("grasptk", path=os.path.dirname(sys.executable))
    assert exe, "console script grasptk not installed beside this Python"
    out = subprocess.run([exe, "--help"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0
    for cmd in ("info", "eval", "split", "bench"):
        assert cmd in out.stdout
    # heavy libraries stay out of `import toolkit.cli` / `import toolkit.geometry`
    code = "import sys, toolkit.cli, toolkit.geometry, toolkit.metrics; print(sorted(m for m in ('torch','ultralytics','open3d') if m in sys.modules))"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.stdout.strip() == "[]", res.stdout + res.stderr
