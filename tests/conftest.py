"""Shared fixtures.

* ``shared_data``: the real third-party test data folder, ``$GRASPTK_SHARED_DATA`` or
  ``../shared/data`` beside the repository; tests that need it skip with the reason when absent.
* ``cornell_sample``: ``<shared_data>/cornell-sample`` (real Cornell scenes pcd0100..pcd0129).
* ``synth_root``: a small seeded synthetic Cornell-layout set, generated once per test session.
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
