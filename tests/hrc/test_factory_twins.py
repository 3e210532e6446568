"""The factory commander's plain-float, batched and once-computed shortcuts give the numbers of
the array versions they replace (kept here as references), up to round-off."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hrc.experiments.closed_loop import SimulationConfig
from hrc.experiments.factory import FactoryConfig, FactoryRun, FactorySpec
from navstack.geometry import Pose2D


@pytest.fixture(scope="module")
def run() -> FactoryRun:
    return FactoryRun(FactorySpec(iterations=1, goal_b_every=0), SimulationConfig(),
                      FactoryConfig())


def test_car_outlines_are_the_corners_of_the_near_cars(run):
    layout, margin = run.layout, run.factory.map_margin_m
    edge = margin + 3 - layout.cars.first_car_x_b_m       # a car's centre at x_W = +-reach
    at_the_reach = [edge + d for d in (-1e-9, 0.0, 1e-9, 2e-6, -2e-6)] + \
        [-2 * margin - 6 + edge + d for d in (-1e-9, 0.0, 1e-9)]
    for p_b in (0.0, 0.37, 5.9, 12.3456789, -3.2, *at_the_reach):
        near = [i for i in layout.cars_on_belt(p_b)
                if abs(layout.cars.car_pose_w(i, p_b).x) <= margin + 3]
        expected = np.array([layout.car_corners_w(i, p_b) for i in near]).reshape(-1, 4, 2)
        got = run._car_outlines(p_b)
        assert got.shape == expected.shape      # the same cars, to the last bit of x_W
        np.testing.assert_allclose(got, expected, rtol=0.0, atol=1e-12)


def test_the_observations_floor_velocity_and_belt_contact_are_the_array_versions(run):
    rng = np.random.default_rng(4)
    surface = run.loop.controller.surface
    belt = surface.belts[0]
    across = belt.frame_w.transform([[0.0, -0.5], [0.0, belt.width_m + 0.5]])
    seen = set()
    for t_s in (0.0, 3.7, 40.0):
        for _ in range(40):
            x, y = across[0] + rng.uniform(0.0, 1.0) * (across[1] - across[0]) + \
                rng.normal(0.0, 0.3, 2)
            estimate = Pose2D(float(x), float(y), float(rng.uniform(-math.pi, math.pi)))
            obs = run.observe(t_s, estimate)
            floor = surface.velocity_at(estimate.position[None], t_s)[0]
            footprint = estimate.transform(run.loop.config.geometry.footprint_r)
            assert obs.floor_velocity_w == (float(floor[0]), float(floor[1]))
            assert obs.touches_belt == bool(surface.on_belt(footprint).any())
            seen.add((obs.touches_belt, obs.floor_velocity_w != (0.0, 0.0)))
    assert seen == {(False, False), (True, False), (True, True)}
