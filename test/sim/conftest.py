"""Sim test settings: a private mesh cache per run and the small-image CI profile."""

from pathlib import Path

import pytest

from edf_ros.config import load_config
from edf_ros.sim import SimConfig

SIM_YAML = Path(__file__).resolve().parents[2] / "config" / "sim.yaml"


@pytest.fixture(scope="session", autouse=True)
def _mesh_cache(tmp_path_factory):
    mp = pytest.MonkeyPatch()
    mp.setenv("EDF_ROS_CACHE", str(tmp_path_factory.mktemp("edf_cache")))
    yield
    mp.undo()


@pytest.fixture(scope="session")
def ci_config() -> SimConfig:
    return load_config(SimConfig, SIM_YAML, section="ci")
