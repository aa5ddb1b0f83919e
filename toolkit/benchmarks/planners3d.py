"""``grasptk bench planners3d``: the point-cloud planners' speed and their results on real clouds.

Rows:

* ``segmentation``: :func:`toolkit.pointcloud.segment_cloud` on a ray-cast 640x480 organized
  cloud (three objects on a table), target 500 ms.
* ``cutting_plane/<object>`` and ``primitives/<object>``: one object's planning (the
  ``plan_object`` step, up to 20k points), targets 100 ms and 200 ms median.
* ``real/<planner>/<file>``: the real clouds in ``<shared data>/pointclouds`` (when present):
  primitive found (milk carton = box, spray can = cylinder, mug = cylinder with its handle as a
  protrusion), every grasp within the gripper's limits, and the largest distance of a contact to
  the cloud.
* ``scene/<planner>/<file>``: a whole Kinect frame (floor, laptop, box, furniture behind): the
  support plane found, the laptop and the box separate objects, each grasped (else its reason
  and the row fails), and
  the time of one ``plan_cloud_file`` (read + segmentation + planning), target 10 s.

Times are medians over ``--repeat`` runs (default 7; 2 with ``--quick``) after one warm-up run.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from toolkit import pointcloud as pc
from toolkit.benchmarks import median_ms
from toolkit.planners import common3d as c3
from toolkit.planners.cutting_plane import CuttingPlanePlanner
from toolkit.planners.primitives import PrimitivesPlanner

HELP = "point-cloud planners: segmentation and per-object times, results on real clouds"

OBJECTS = {  # name: (kind, size, view)
    "box_20k": ("box", (0.08, 0.12, 0.20), {"distance_m": 0.42, "yaw_deg": 30}),
    "cylinder_20k": ("cylinder", (0.045, 0.20), {"distance_m": 0.36}),
    "mug": ("mug", (0.04, 0.10), {"distance_m": 0.5, "yaw_deg": -60}),
    "sphere": ("sphere", (0.045,), {"distance_m": 0.45}),
}
MAX_OBJECT_POINTS = 20_000

REAL = {"pcl/milk.pcd": ("box", False), "gpd/krylon.pcd": ("cylinder", False),
        "gpd/table_mug.pcd": ("cylinder", True)}


def scene_cloud_640() -> np.ndarray:
    """``(480, 640, 3)`` organized cloud: a box, a mug and a ball on a table, 0.8 m away."""
    meshes = [c3.primitive_mesh("box", (0.06, 0.1, 0.18), center=(-0.15, 0.02, 0), yaw_deg=20),
              c3.primitive_mesh("mug", (0.04, 0.1), center=(0.0, 0.05, 0), yaw_deg=-40),
              c3.primitive_mesh("sphere", (0.035,), center=(0.15, -0.02, 0)),
              c3.primitive_mesh("table", (1.5, 1.5, 0.02))]
    target = (0.0, 0.0, 0.05)
    T = c3.look_at(c3.camera_eye(0.8, 45.0, -90.0, target), target)
    return c3.render_view(meshes, c3.cornell_K(), T, 640, 480, noise_m=0.0015, seed=0)


def object_cloud(kind, size, view) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """One object's points (at most 20k, the nearest-to-centroid subset beyond), up, plane."""
    org = c3.render_object(kind, size, noise_m=0.0015, seed=1, **view)
    seg = pc.segment_cloud(org.reshape(-1, 3))
    pts = org.reshape(-1, 3)[seg.clusters[0]]
    if len(pts) > MAX_OBJECT_POINTS:
        keep = np.random.default_rng(0).choice(len(pts), MAX_OBJECT_POINTS, replace=False)
        pts = pts[np.sort(keep)]
    return pts, seg.up, seg.plane


def _shared_pointclouds() -> Path | None:
    env = os.environ.get("GRASPTK_SHARED_DATA")
    base = Path(env) if env else Path(__file__).resolve().parents[2].parent / "shared" / "data"
    d = base / "pointclouds"
    return d if d.is_dir() else None


def real_rows(repeat: int) -> list[dict]:
    root = _shared_pointclouds()
    if root is None:
        return [{"name": "real", "ok": True, "note": "shared pointclouds not found; skipped"}]
    rows = []
    for planner in (PrimitivesPlanner(), CuttingPlanePlanner()):
        cfg = planner.Config()
        lim = cfg.gripper
        for rel, (expected, handle) in REAL.items():
            path = root / rel
            cloud = pc.read_cloud(path).points_m
            res = planner.plan_cloud_file(path, cfg)
            grasps = [g for o in res["objects"] for g in o["grasps"]]
            widths = [g["width"] for g in grasps]
            seps = [float(np.linalg.norm(np.subtract(*g["contacts"]))) for g in grasps]
            within = all(lim.min_width_m <= w <= lim.max_width_m for w in widths) and \
                all(s >= lim.min_width_m for s in seps)
            contact_mm = max((float(pc.nearest_distances(np.array(g["contacts"]), cloud).max()) * 1000
                              for g in grasps), default=None)  # None: no grasp (JSON has no NaN)
            row = {"name": f"real/{planner.name}/{rel}", "n_points": len(cloud),
                   "n_objects": len(res["objects"]), "n_grasps": len(grasps),
                   "median_ms": median_ms(lambda p=path, pl=planner, c=cfg: pl.plan_cloud_file(p, c),
                                           max(1, repeat // 3)),
                   "within_limits": within, "max_contact_to_cloud_mm": None if contact_mm is None else round(contact_mm, 4)}
            ok = bool(grasps) and within and contact_mm < 1.0
            if planner.name == "primitives" and res["objects"]:
                obj = res["objects"][0]
                row["primitive"] = obj["primitive"]
                row["expected"] = expected + (" + handle" if handle else "")
                row["protrusions"] = len(obj.get("protrusions", []))
                ok = ok and obj["primitive"] == expected and (row["protrusions"] >= 1) == handle
                row["kinds"] = ",".join(sorted({g["kind"] for g in obj["grasps"]}))
            elif res["objects"]:
                row["best_rank"] = res["objects"][0]["grasps"][0]["rank"] if grasps else None
            row["ok"] = ok
            rows.append(row)
    return rows


# real scenes with a support plane and a background beyond it: objects expected by centroid
# (camera frame, m; +-5 cm), from PROVENANCE.md's description of the frame
SCENES = {"pcl/floor_laptop_box.pcd": {"laptop": (-0.10, 0.82), "box": (0.19, 0.90)}}


def scene_rows(repeat: int) -> list[dict]:
    """``scene/<planner>/<file>``: plane found, each expected object its own cluster, its grasps
    (count, contacts' largest distance to the cloud, or the planner's reason) and the run time
    of ``plan_cloud_file`` (target 10 s)."""
    root = _shared_pointclouds()
    if root is None:
        return [{"name": "scene", "ok": True, "note": "shared pointclouds not found; skipped"}]
    rows = []
    for rel, expected in SCENES.items():
        path = root / rel
        if not path.is_file():
            continue
        cloud = pc.read_cloud(path).points_m
        for planner in (PrimitivesPlanner(), CuttingPlanePlanner()):
            cfg = planner.Config()
            res = planner.plan_cloud_file(path, cfg)
            row = {"name": f"scene/{planner.name}/{rel}", "n_points": len(cloud),
                   "plane": res["table_plane"] is not None, "n_objects": len(res["objects"]),
                   "median_ms": median_ms(lambda p=path, pl=planner, c=cfg: pl.plan_cloud_file(p, c),
                                           max(1, repeat // 3)), "target": "<= 10000 ms"}
            ok = row["plane"] and row["median_ms"] <= 10000
            for name, (x, z) in expected.items():
                hits = [o for o in res["objects"] if abs(o["centroid"][0] - x) < 0.05
                        and abs(o["centroid"][2] - z) < 0.05]
                ok = ok and len(hits) == 1
                if not hits:
                    row[name] = "not found"
                    continue
                g = hits[0]["grasps"]
                ok = ok and bool(g)  # every expected object is grasped (issue 16)
                dist = max((float(pc.nearest_distances(np.array(x["contacts"]), cloud).max())
                            for x in g), default=0.0)  # only read when there are grasps
                row[name] = (f"{len(g)} grasps, contacts <= {1000 * dist:.3f} mm from the cloud" if g
                             else hits[0].get("reason", "no grasp"))
            row["ok"] = bool(ok)
            rows.append(row)
    return rows


def run(args) -> list[dict]:
    quick = bool(getattr(args, "quick", False))
    repeat = getattr(args, "repeat", None) or (2 if quick else 7)
    rows = []
    org = scene_cloud_640()
    flat = org.reshape(-1, 3)
    seg_cfg = pc.CloudSegmentConfig(table="require")
    seg = pc.segment_cloud(flat, seg_cfg)
    ms = median_ms(lambda: pc.segment_cloud(flat, seg_cfg), repeat)
    rows.append({"name": "segmentation/640x480", "n_points": int(np.isfinite(flat[:, 2]).sum()),
                 "n_objects": len(seg.clusters), "median_ms": ms, "target": "<= 500 ms",
                 "ok": ms <= 500 and len(seg.clusters) == 3})
    planners = [(CuttingPlanePlanner(), 100.0), (PrimitivesPlanner(), 200.0)]
    objects = OBJECTS if not quick else {k: OBJECTS[k] for k in ("box_20k", "mug")}
    for name, (kind, size, view) in objects.items():
        pts, up, plane = object_cloud(kind, size, view)
        for planner, target in planners:
            cfg = planner.Config()
            def once(p=pts, pl=planner, c=cfg, u=up, tp=plane):
                return pl.plan_object(p, u, np.zeros(3), c, table_plane=tp)

            ms = median_ms(once, repeat)
            res = planner.plan_object(pts, up, np.zeros(3), cfg, table_plane=plane)
            row = {"name": f"{planner.name}/{name}", "n_points": len(pts), "n_grasps": len(res.grasps),
                   "median_ms": ms, "target": f"<= {target:g} ms", "ok": ms <= target}
            if "primitive" in res.info:
                row["primitive"] = res.info["primitive"]
            rows.append(row)
    rows += real_rows(repeat)
    rows += scene_rows(repeat)
    return rows
