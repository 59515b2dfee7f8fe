"""Place checks judge where the placed object comes to rest."""

import numpy as np
import pytest

from edf_ros.sim.config import ExecutionConfig
from edf_ros.sim.tasks.base import check_rest_on_fixture, settle
from edf_ros.sim.world import SimWorld


def _sliding_block(speed_m_s: float) -> SimWorld:
    """A block on a plate, sliding on nearly no friction: it stops after about 2 s,
    5 cm on, still on the plate."""
    world = SimWorld()
    for name, half, z in (("table", 0.5, -0.025), ("fixture", 0.1, 0.005)):
        T = np.eye(4)
        T[2, 3] = z
        world.add_box(name, [half, half, abs(z)], T, [1, 1, 1, 1])
    T = np.eye(4)
    T[2, 3] = 0.0301
    body = world.add_box("target", [0.02, 0.02, 0.02], T, [1, 0, 0, 1], mass_kg=0.2)
    world.client.changeDynamics(body, -1, lateralFriction=0.004)
    world.client.resetBaseVelocity(body, [speed_m_s, 0, 0], [0, 0, 0])
    return world


def test_an_object_still_sliding_at_the_minimum_is_judged_once_at_rest():
    world = _sliding_block(0.05)
    result = check_rest_on_fixture(world, ExecutionConfig(rest_check_s=1.0), 0.1)
    assert result and result.reason == ""
    linear, angular = world.velocity("target")
    assert linear <= 0.02 and angular <= 0.5  # at rest, as the check counts it
    assert world.object_pose("target")[0, 3] > 0.03  # it slid on after the minimum


def test_an_object_still_moving_at_the_limit_fails_as_still_moving():
    world = _sliding_block(0.05)
    execution = ExecutionConfig(rest_check_s=1.0, settle_limit_s=1.0)
    result = check_rest_on_fixture(world, execution, 0.1)
    assert not result and result.reason.startswith("object still moving")


@pytest.mark.parametrize("speed_m_s", [0.0, 0.05])
def test_settle_waits_no_longer_than_the_object_moves(speed_m_s):
    world = _sliding_block(speed_m_s)
    start = world.time_s
    linear, _ = settle(world, "target", 0.5, 5.0, 0.02, 0.5)
    waited = world.time_s - start
    assert linear <= 0.02
    if speed_m_s == 0:  # at rest already: the minimum and one confirming read
        assert waited == pytest.approx(0.6, abs=1e-6)
    else:  # below 0.02 m/s after about 1.6 s
        assert 1.2 < waited < 2.5
