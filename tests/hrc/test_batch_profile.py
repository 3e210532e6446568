"""The batch fidelity profile (data/robots/rob_at_work_3_batch.toml): what it changes, and
that the moving-floor figures still hold with it."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hrc.experiments.closed_loop import SimulationConfig
from hrc.experiments.crossing import CrossingSpec, run_crossing
from hrc.experiments.factory import FactorySpec, run_factory
from hrc.experiments.hold import HoldSpec, run_hold
from hrc.world.physics import MovingFloorWorld, WorldConfig
from navstack.config import load_toml
from navstack.errors import ConfigError
from navstack.geometry import Pose2D
from navstack.robot import ROB_AT_WORK_3
from navstack.surface import Belt, SpeedSchedule, Surface

BATCH = Path(__file__).parents[2] / "data" / "robots" / "rob_at_work_3_batch.toml"


@pytest.fixture(scope="module")
def batch() -> SimulationConfig:
    return load_toml(SimulationConfig, BATCH)


def test_batch_changes_only_rates_steps_beams_and_the_flow(batch):
    full = SimulationConfig()
    assert batch.control_rate_hz == 25.0
    assert (batch.world.dt_s, batch.world.substeps) == (0.02, 4)
    assert batch.world.dt_s / batch.world.substeps == 0.005
    assert (batch.laser.rate_hz, batch.laser.beams) == (5.0, 181)
    assert not batch.perception.optic_flow.enabled
    same = replace(batch, control_rate_hz=full.control_rate_hz, world=full.world,
                   laser=full.laser, perception=full.perception)
    assert same == full


@pytest.mark.parametrize("dt_s, substeps", [(0.005, 5), (0.02, 4)])
def test_locked_wheels_ride_the_belt_at_either_step(dt_s, substeps):
    belt = Belt(Pose2D(0.0, 0.0, 0.0), 2.0, SpeedSchedule.constant(0.1))
    world = MovingFloorWorld(WorldConfig(dt_s=dt_s, substeps=substeps), ROB_AT_WORK_3,
                             Surface((belt,)), Pose2D(0.0, 1.0, 0.3), np.random.default_rng(0))
    for _ in range(round(2.0 / dt_s)):
        world.step(np.zeros(4), np.zeros(4))
    assert abs(world.twist_w.vx - 0.1) * 1000 < 0.1          # mm/s
    assert abs(world.twist_w.vy) * 1000 < 0.1
    assert abs(world.twist_w.omega) < 1e-4


@pytest.mark.parametrize("heading", [0.0, 90.0])
def test_batch_crossing_stays_within_a_centimetre(batch, heading):
    metrics = run_crossing(CrossingSpec(heading_deg=heading), batch)["metrics"]
    assert metrics["crossed"] and metrics["localization"] == "ekf"
    assert metrics["max_deviation_m"] < 0.01                 # paper: < 0.04 m


def test_batch_hold_keeps_station_within_a_few_millimetres(batch):
    metrics = run_hold(HoldSpec(), batch)["metrics"]
    assert metrics["mean_deviation_m"] < 0.005               # paper: < 0.02 m


def test_substeps_longer_than_5_ms_are_refused():
    with pytest.raises(ConfigError, match=r"substeps: expected dt_s / substeps <= 0.005 s"):
        WorldConfig(dt_s=0.02, substeps=2)


def test_batch_factory_iteration_through_belt_stops_meets_the_full_figures(batch):
    """The issue's scenario at batch fidelity: Goal-B, a belt stop during the approach and
    one during the task, the worker walking."""
    spec = FactorySpec(iterations=1, goal_b_every=1, scripted_stops=((3.0, 4.0), (20.0, 8.0)))
    metrics = run_factory(spec, batch)["metrics"]
    assert metrics["completed"] == 1 and metrics["goal_b_iterations"] == 1
    assert metrics["collisions"] == 0
    assert metrics["belt_stops_during_approach"] >= 1 and metrics["belt_stops_during_task"] >= 1
    assert metrics["transitions"] >= 2 and metrics["transitions_without_line_update"] == 0
    assert metrics["station_keeping_mean_deviation_m"] < 0.005        # full: 0.6 mm
    assert 50.0 < metrics["navigation_time_s"]["mean"] < 65.0          # full: 56.95 s
