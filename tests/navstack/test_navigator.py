"""Footprint inflation, the clearance field, and the navigator to a static and a moving goal."""

from __future__ import annotations

import math

import numpy as np
import pytest

from navstack.geometry import point_polygon_distance_m
from navstack.planning.costmap import LETHAL, Costmap, CostmapConfig, footprint_dilation
from navstack.planning.navigator import Navigator, NavigatorConfig, Obstacles
from navstack.robot import ROB_AT_WORK_3

FOOTPRINT = ROB_AT_WORK_3.footprint_r          # 1.03 x 0.57 m


def test_footprint_dilation_of_one_cell_is_the_footprint_at_its_heading():
    occupied = np.zeros((61, 61), dtype=bool)
    occupied[30, 30] = True
    for heading, (along_x, along_y) in ((0.0, (1.03, 0.57)), (math.pi / 2, (0.57, 1.03))):
        lethal = footprint_dilation(occupied, FOOTPRINT, heading, 0.05)
        rows, cols = np.nonzero(lethal)
        # the cells whose centre is within half a cell of the rectangle: its size +- a cell
        assert (cols.max() - cols.min()) * 0.05 == pytest.approx(along_x, abs=0.05)
        assert (rows.max() - rows.min()) * 0.05 == pytest.approx(along_y, abs=0.05)


def test_footprint_dilation_at_45_degrees_is_a_rotated_rectangle():
    occupied = np.zeros((61, 61), dtype=bool)
    occupied[30, 30] = True
    lethal = footprint_dilation(occupied, FOOTPRINT, math.pi / 4, 0.05)
    corners = FOOTPRINT @ np.array([[1, 1], [-1, 1]]) / math.sqrt(2)     # rotated by 45 deg
    rows, cols = np.nonzero(lethal)
    offsets = np.stack([cols - 30, rows - 30], axis=1) * 0.05
    outside = [point_polygon_distance_m(corners, p) for p in offsets]
    assert max(outside) <= 0.5 * 0.05 * math.sqrt(2) + 1e-9
    assert lethal.sum() * 0.05**2 == pytest.approx(1.03 * 0.57, rel=0.25)


def test_clearance_field_is_the_distance_to_the_footprint_inflated_wall():
    config = CostmapConfig(resolution_m=0.02)
    costmap = Costmap.covering((0.0, 0.0), (4.0, 3.0), config)
    costmap.mark_segments(np.array([[[0.0, 1.0], [4.0, 1.0]]]))       # a wall along y = 1
    costmap.inflate(FOOTPRINT, heading_rad=0.0)       # long side along x, 0.285 m half-width
    for y in (1.6, 2.0, 2.5):
        clearance = costmap.clearance_at([[2.0, y]])[0]
        assert clearance == pytest.approx(y - 1.0 - 0.285, abs=0.03)
    assert costmap.cost[costmap.cell_of((2.0, 1.2))] == LETHAL
    assert costmap.clearance_at([[-1.0, 2.0]])[0] == 0.0              # off the map


def test_mark_polygons_fills_a_car():
    costmap = Costmap.covering((-5.0, -5.0), (5.0, 5.0), CostmapConfig(resolution_m=0.05))
    car = np.array([[2.25, 0.9], [-2.25, 0.9], [-2.25, -0.9], [2.25, -0.9]])
    costmap.mark_polygons(car[None])
    area = costmap.occupied.sum() * 0.05**2       # grows by at most a cell all round
    assert 4.5 * 1.8 <= area <= (4.5 + 0.1) * (1.8 + 0.1)
    assert costmap.occupied[costmap.cell_of((0.0, 0.0))]


def _navigator(**kwargs) -> Navigator:
    config = NavigatorConfig(costmap=CostmapConfig(resolution_m=0.05), **kwargs)
    static = Costmap.covering((-6.0, -4.0), (6.0, 4.0), config.costmap)
    return Navigator(static, FOOTPRINT, config, heading_rad=math.pi / 2)


def _drive(navigator, start, goal_at, goal_velocity, obstacles_at, duration_s, dt=0.05):
    """Move an ideal robot with the navigator's velocity; (positions, goals, feasible)."""
    robot = np.array(start, float)
    navigator.plan(robot, goal_at(0.0), goal_velocity, obstacles_at(0.0), math.pi / 2)
    robots, goals, feasible = [], [], []
    for k in range(round(duration_s / dt)):
        t = k * dt
        velocity, band = navigator.step(robot, goal_at(t), goal_velocity, obstacles_at(t))
        robot = robot + velocity * dt
        robots.append(robot)
        goals.append(goal_at(t + dt))
        feasible.append(band.feasible)
    return np.array(robots), np.array(goals), np.array(feasible)


def test_navigator_goes_round_a_box_keeping_the_footprint_clear():
    navigator = _navigator()
    box = np.array([[0.6, 0.5], [-0.6, 0.5], [-0.6, -0.5], [0.6, -0.5]])
    obstacles = Obstacles(box[None], np.zeros((0, 2)))
    robots, _, feasible = _drive(navigator, (0.0, -2.5), lambda t: np.array([0.0, 2.5]),
                                 np.zeros(2), lambda t: obstacles, 25.0)
    assert feasible.all()
    assert np.linalg.norm(robots[-1] - [0.0, 2.5]) < 0.03
    # heading pi/2: the footprint's long side is along y. Its gap to the box, from corners:
    footprints = [np.array([[p[0] + dx, p[1] + dy] for dx, dy in ((0.285, 0.515),
                  (-0.285, 0.515), (-0.285, -0.515), (0.285, -0.515))]) for p in robots]
    gaps = [_polygon_gap(f, box) for f in footprints]
    assert min(gaps) > 0.0


def _polygon_gap(a: np.ndarray, b: np.ndarray) -> float:
    """Smallest distance between two convex polygons that do not overlap (0 if they do)."""
    d = min(min(point_polygon_distance_m(b, p) for p in a),
            min(point_polygon_distance_m(a, p) for p in b))
    return d


def test_navigator_meets_a_goal_moving_at_belt_speed_and_moves_with_it():
    navigator = _navigator()
    u = np.array([0.0789, 0.0])
    robots, goals, feasible = _drive(navigator, (0.0, -3.0),
                                     lambda t: np.array([-2.0, 1.0]) + u * t, u,
                                     lambda t: Obstacles(), 30.0)
    assert feasible.all()
    error = np.linalg.norm(robots - goals, axis=1)
    arrived = np.flatnonzero(error < 0.03)
    assert len(arrived) and arrived[0] * 0.05 < 15.0     # 4.2 m away, 0.5 m/s cruise
    assert error[arrived[0]:].max() < 0.03               # and then it rides along
    velocity = np.diff(robots[-40:], axis=0) / 0.05
    assert np.abs(velocity - u).max() < 0.005            # moving with the goal, within 5 mm/s
