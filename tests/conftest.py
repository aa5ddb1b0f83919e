"""Shared fixtures.

* ``shared_data``: the real third-party test data folder, ``$GRASPTK_SHARED_DATA`` or
  ``../shared/data`` beside the repository; tests that need it skip with the reason when absent.
* ``cornell_sample``: ``<shared_data>/cornell-sample`` (real Cornell scenes pcd0100..pcd0129).
* ``synth_root``: a small seeded synthetic Cornell-layout set, generated once per test session.
* ``ray_cluster`` / ``ray_driver``: a real two-node Ray cluster on 127.0.0.1, started once per session.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def shared_data_dir() -> Path:
    return Path(os.environ.get("GRASPTK_SHARED_DATA", REPO.parent / "shared" / "data"))


@pytest.fixture(scope="session")
def shared_data() -> Path:
    d = shared_data_dir()
    if not d.is_dir():
        pytest.skip(f"real test data not found at {d} (set GRASPTK_SHARED_DATA to its folder)")
    return d


@pytest.fixture(scope="session")
def cornell_sample(shared_data: Path) -> Path:
    d = shared_data / "cornell-sample"
    if not d.is_dir():
        pytest.skip(f"Cornell sample not found at {d}")
    return d


@pytest.fixture(scope="session")
def pointclouds_dir(shared_data: Path) -> Path:
    d = shared_data / "pointclouds"
    if not d.is_dir():
        pytest.skip(f"real point clouds not found at {d}")
    return d


SYNTH_SCENES = 24
SYNTH_SEED = 7


@pytest.fixture(scope="session")
def synth_root(tmp_path_factory) -> Path:
    """A seeded synthetic set (``SYNTH_SCENES`` scenes, seed ``SYNTH_SEED``), made once per session."""
    from toolkit import synth

    out = tmp_path_factory.mktemp("synth") / "cornell"
    synth.generate_dataset(out, n_scenes=SYNTH_SCENES, seed=SYNTH_SEED)
    return out


@pytest.fixture(scope="session")
def ray_cluster():
    """A real two-node Ray cluster on 127.0.0.1 (1 CPU per node), shared by the session's Ray tests.

    Ray's own test utility (``ray.cluster_utils.Cluster``) starts it with
    ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0`` (loopback) and ``RAY_AUTH_MODE=disabled`` in the
    environment, which every process started from here (CLI subprocesses included) inherits. This
    process is connected as a driver; the fixture yields the cluster's ``HOST:PORT`` and stops the
    cluster at the end of the session, whatever happened.
    """
    pytest.importorskip("ray", reason='Ray not installed (pip install "grasptk[ray]")')
    from toolkit.executor import loopback_ray_env

    saved = {k: os.environ.get(k) for k in loopback_ray_env()}
    os.environ.update(loopback_ray_env())
    import ray
    from ray.cluster_utils import Cluster

    cluster = None
    try:
        cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False})
        cluster.add_node(num_cpus=1)
        cluster.wait_for_nodes()
        ray.init(address=cluster.address, logging_level="WARNING", log_to_driver=False)
        yield cluster.address
    finally:
        if ray.is_initialized():
            ray.shutdown()
        if cluster is not None:
            cluster.shutdown()
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@pytest.fixture
def ray_driver(ray_cluster):
    """The session cluster's address, with this process connected to it (again, if a test left)."""
    import ray

    if not ray.is_initialized():
        ray.init(address=ray_cluster, logging_level="WARNING", log_to_driver=False)
    return ray_cluster
