"""grasptk: robotic-grasp research toolkit (import package `toolkit`)."""

__version__ = "0.1.0"

