"""The workstation layout: the default file, its geometry, and strict validation."""

import dataclasses
import math
import re
from pathlib import Path

import numpy as np
import pytest

import hrc.layout as layout_module
from hrc.layout import Layout, default_layout_path, load_layout
from navstack.errors import ConfigError
from navstack.geometry import Pose2D
from navstack.map import StaticMap
from navstack.robot import ROB_AT_WORK_3
from navstack.surface import Surface

FOOTPRINT = ROB_AT_WORK_3.footprint_r


@pytest.fixture(scope="module")
def layout() -> Layout:
    return load_layout(default_layout_path())


def _edit(text: str, header: str, key: str, value: str | None, nth: int = 0) -> str:
    """Set (or, with value None, delete) ``key`` in the nth table headed ``header``."""
    lines, seen, done, current = text.splitlines(keepends=True), -1, False, None
    for i, line in enumerate(lines):
        if line.startswith("["):
            current = line.strip()
            seen += current == header
            continue
        if not done and current == header and seen == nth and line.startswith(f"{key} ="):
            lines[i] = "" if value is None else f"{key} = {value}\n"
            done = True
    assert done, (header, key)
    return "".join(lines)


def _load_bad(tmp_path: Path, text: str) -> str:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_layout(path)
    message = str(err.value)
    assert "\n" not in message
    assert message.startswith(f"{path}: ")
    return message


@pytest.fixture
def text() -> str:
    return default_layout_path().read_text()


def test_default_layout_loads(layout):
    assert default_layout_path().is_file()
    assert layout.name == "fig2-workstation"
    assert layout.source == default_layout_path()
    assert layout.belt.width_m == 5.0
    assert layout.belt.speed.speed_at(100.0) == pytest.approx(0.0789)
    assert (layout.cars.car_length_m, layout.cars.car_width_m) == (4.5, 1.8)
    assert layout.cars.spacing_m == 6.0
    assert layout.start_w == Pose2D(0.0, -3.0, math.pi / 2)
    assert len(layout.human_goals) == 4
    assert isinstance(layout.surface(), Surface)
    assert not layout.surface().on_belt(layout.start_w.transform(FOOTPRINT)).any()
    assert not layout.surface().on_belt(layout.human_goal_points_w).any()


def test_static_map_counts_segments_and_corners(layout):
    static = layout.static_map()
    assert isinstance(static, StaticMap)
    # 1 wall polyline of 3 segments, 3 columns and 2 fixtures of 4 sides each
    assert len(static.features_w.segments) == 3 + 4 * 3 + 4 * 2
    # the 2 back corners where wall segments meet, 4 corners per column and fixture
    assert len(static.features_w.corners) == 2 + 4 * 3 + 4 * 2
    assert (-3.0, -5.0) in static.features_w.corners
    assert (3.0, -5.0) in static.features_w.corners
    assert static.belt is layout.belt and static.cars is layout.cars
    assert len(layout.cars.features_i.segments) == 4
    assert sorted(layout.cars.features_i.corners) == [(-2.25, -0.9), (-2.25, 0.9),
                                                      (2.25, -0.9), (2.25, 0.9)]


def test_car_pose_moves_along_the_belt_by_the_belt_position(layout):
    p0, p1 = 1.3, 4.05
    a, b = layout.cars.car_pose_w(0, p0), layout.cars.car_pose_w(0, p1)
    np.testing.assert_allclose(b.position - a.position,
                               (p1 - p0) * layout.belt.direction_w, atol=1e-12)
    assert b.theta == a.theta
    # car 1 follows car 0 by exactly one spacing
    np.testing.assert_allclose(layout.cars.car_pose_w(0, p0).position
                               - layout.cars.car_pose_w(1, p0).position,
                               (6.0, 0.0), atol=1e-12)
    # car 0 is at the workstation (x_W = 0) at some time: p_b = 1 m
    assert layout.cars.car_pose_w(0, 1.0).x == pytest.approx(0.0)


def test_goal_a_is_on_the_belt_and_moves_with_the_car(layout):
    surface = layout.surface()
    for p_b in (0.0, 2.0, 7.5):
        goal = layout.goal_a_w(p_b)
        assert surface.on_belt(goal.transform(FOOTPRINT)).all()
        assert layout.footprint_conflict(goal, FOOTPRINT, p_b) is None
        car = layout.cars.car_pose_w(0, p_b)
        np.testing.assert_allclose(car.inverse_transform(goal.position), (0.0, -1.65),
                                   atol=1e-12)
        # faces the car: its x axis points at the car's centre
        to_car = car.position - goal.position
        assert math.atan2(to_car[1], to_car[0]) == pytest.approx(goal.theta)
    np.testing.assert_allclose(layout.goal_a_w(3.0).position - layout.goal_a_w(0.0).position,
                               (3.0, 0.0), atol=1e-12)
    goal_b = layout.goal_b_w(0.0)
    assert surface.on_belt(goal_b.transform(FOOTPRINT)).all()
    assert goal_b.y > layout.cars.car_pose_w(0, 0.0).y + 0.9


def _conflict_exhaustively(layout: Layout, pose: Pose2D, p_b: float) -> str | None:
    """What footprint_conflict names first when every obstacle gets its exact test (no
    reach tests): a part of its message."""
    poly = pose.transform(FOOTPRINT)
    half = 0.5 * layout.wall_thickness_m
    for k, wall in enumerate(layout.walls):
        if layout_module._segment_polygon_distance(wall.points, poly) < half + 1e-9:
            return f"wall segment {k} ("
    for box in layout.boxes:
        if layout_module._convex_overlap(poly, box.corners_w):
            return f"{box.kind} '{box.name}'"
    for i in layout.cars_on_belt(p_b):
        if layout_module._convex_overlap(poly, layout.car_corners_w(i, p_b)):
            return f"car {i} (at p_b"
    return None


def _touching(face: float, normal: tuple[float, float], along: float, theta: float,
              gap: float) -> Pose2D:
    """The pose at heading theta whose footprint is ``gap`` from the line ``normal . p =
    face``, on the side the normal points to, its centre at ``along`` on the line."""
    nx, ny = normal
    reach = -float(np.min(Pose2D(0.0, 0.0, theta).transform(FOOTPRINT) @ (nx, ny)))
    offset = face + reach + gap                       # centre's distance along the normal
    return Pose2D(offset * nx - along * ny, offset * ny + along * nx, theta)


def test_reach_tests_keep_every_conflict_and_every_clearance(layout):
    # footprints within -1e-6..1e-6 m of touching walls, boxes and cars: some with a corner
    # first (the reach tests' edge: a corner on the normal), some at random headings
    rng = np.random.default_rng(5)
    corner = math.atan2(FOOTPRINT[0, 1], FOOTPRINT[0, 0])
    poses = []
    for gap in (-1e-6, -2e-9, -1e-9, -1e-12, 0.0, 1e-12, 1e-9, 2e-9, 1e-6):
        for theta in [math.pi - corner, corner - math.pi / 2, *rng.uniform(-math.pi, math.pi, 2)]:
            along = float(rng.uniform(-0.2, 0.2))
            poses += [(_touching(-2.9, (1.0, 0.0), -2.0 + along, theta, gap), 0.0),  # x_W = -3
                      (_touching(-4.9, (0.0, 1.0), -1.0 + along, theta, gap), 0.0)]  # y_W = -5
            for box in layout.boxes:
                x, y = box.pose_w.x, box.pose_w.y
                poses += [(_touching(x + box.length_m / 2, (1.0, 0.0), y + along, theta, gap),
                           0.0),
                          (_touching(-(y - box.width_m / 2), (0.0, -1.0), -x + along, theta,
                                     gap), 0.0)]
            for p_b in (0.0, 3.7):                     # car 0 at x_W = p_b - 1, y_W = 2.5
                poses += [(_touching(-1.6, (0.0, -1.0), -(p_b - 1.0) + along, theta, gap), p_b),
                          (_touching(p_b + 1.25, (1.0, 0.0), 2.5 + along, theta, gap), p_b)]
    poses += [(Pose2D(*rng.uniform((-4, -6, -4), (4, 6, 4))), float(rng.uniform(-10, 20)))
              for _ in range(200)]
    hits = 0
    for pose, p_b in poses:
        expected = _conflict_exhaustively(layout, pose, p_b)
        got = layout.footprint_conflict(pose, FOOTPRINT, p_b)
        assert got == expected if expected is None else expected in got, (pose, p_b, got)
        hits += got is not None
    assert 0.2 * len(poses) < hits < 0.8 * len(poses)


def test_obstacle_segments_include_the_cars_sides(layout):
    p_b = 2.4
    segments = layout.obstacle_segments_w(p_b)
    assert segments.ndim == 3 and segments.shape[1:] == (2, 2)
    static = len(layout.static_map().features_w.segments)
    cars = layout.cars_on_belt(p_b)
    assert 0 in cars and len(segments) == static + 4 * len(cars)
    car_sides = layout.cars.car_features_w(0, p_b).segments
    for side in car_sides:
        distance = np.abs(segments - side.points[None]).max(axis=(1, 2))
        assert distance.min() < 1e-9
    # every car on the belt lies within the belt's extent
    xs = [layout.cars.car_pose_w(i, p_b).x for i in cars]
    assert min(xs) >= layout.belt.start_m and max(xs) <= layout.belt.end_m


@pytest.mark.parametrize("belt_yaw_rad, car_yaw_rad", [(0.0, 0.0), (0.7, -0.2), (-2.9, 3.1)])
def test_obstacle_segments_are_the_car_corners(layout, belt_yaw_rad, car_yaw_rad):
    """The batched car sides equal the sides of car_corners_w, car by car, up to round-off,
    also on a turned belt with turned cars."""
    belt = dataclasses.replace(layout.belt, frame_w=Pose2D(1.3, -0.4, belt_yaw_rad))
    cars = dataclasses.replace(layout.cars, belt=belt, yaw_on_belt_rad=car_yaw_rad)
    turned = dataclasses.replace(layout, belt=belt, cars=cars)
    for p_b in (0.0, 2.4, -7.77, 123.456):
        corners = [turned.car_corners_w(i, p_b) for i in turned.cars_on_belt(p_b)]
        expected = np.concatenate([turned._static_segments_w, *[
            np.stack([c, np.roll(c, -1, axis=0)], axis=1) for c in corners]])
        got = turned.obstacle_segments_w(p_b)
        assert got.shape == expected.shape
        np.testing.assert_allclose(got, expected, rtol=0.0, atol=1e-12)


def test_speed_changes_stop_and_restart(tmp_path, text):
    text += ("\n[[belt.speed_changes]]\nt_s = 60.0\nspeed_m_s = 0.0\nramp_s = 0.5\n"
             "\n[[belt.speed_changes]]\nt_s = 90.0\nspeed_m_s = 0.0789\nramp_s = 3.0\n")
    path = tmp_path / "stops.toml"
    path.write_text(text)
    speed = load_layout(path).belt.speed
    assert speed.speed_at(70.0) == 0.0
    assert speed.speed_at(100.0) == pytest.approx(0.0789)
    early = text.replace("t_s = 90.0", "t_s = 60.2")
    message = _load_bad(tmp_path, early)
    assert "belt.speed_changes[1].t_s" in message


def test_unknown_key_names_the_key_and_the_expected_ones(tmp_path, text):
    message = _load_bad(tmp_path, text.replace("width_m = 5.0", "width_cm = 500.0"))
    assert "unknown key 'belt.width_cm'" in message
    assert "did you mean 'width_m'" in message
    assert "expected one of" in message and "speed_m_s" in message
    message = _load_bad(tmp_path, text.replace('name = "C2"', 'name = "C2"\nheight_m = 3.0'))
    assert "unknown key 'columns[1].height_m'" in message
    message = _load_bad(tmp_path, "colour = 'red'\n" + text)
    assert "unknown key 'colour'" in message


def test_missing_key_and_missing_table(tmp_path, text):
    message = _load_bad(tmp_path, _edit(text, "[cars]", "spacing_m", None))
    assert "missing key 'cars.spacing_m'" in message and "in m" in message
    message = _load_bad(tmp_path, _edit(text, "[goal_a]", "yaw_deg", None))
    assert "missing key 'goal_a.yaw_deg'" in message
    cut = re.sub(r"\[start\]\n(.*\n){3}", "", text)
    assert "missing table [start]" in _load_bad(tmp_path, cut)


def test_nan_and_wrong_type(tmp_path, text):
    message = _load_bad(tmp_path, _edit(text, "[belt]", "speed_m_s", "nan"))
    assert "belt.speed_m_s: expected a finite number" in message
    message = _load_bad(tmp_path, _edit(text, "[[columns]]", "x_m", "inf", nth=2))
    assert "columns[2].x_m: expected a finite number" in message
    message = _load_bad(tmp_path, _edit(text, "[start]", "x_m", '"zero"'))
    assert "start.x_m: expected a finite number" in message


def test_out_of_range_values(tmp_path, text):
    message = _load_bad(tmp_path, _edit(text, "[cars]", "length_m", "-4.5"))
    assert "cars.length_m: expected a number > 0" in message
    message = _load_bad(tmp_path, _edit(text, "[belt]", "speed_m_s", "1.5"))
    assert "belt.speed_m_s: expected a number >= -1 <= 1 in m/s, got 1.5" in message
    message = _load_bad(tmp_path, _edit(text, "[cars]", "spacing_m", "4.0"))
    assert "cars.spacing_m: expected a number > the car's length along the belt (4.5 m)" \
        in message
    message = _load_bad(tmp_path, _edit(text, "[cars]", "lateral_y_b_m", "0.5"))
    assert "cars.lateral_y_b_m: expected a number between 0.9 and 4.1 m" in message


def test_a_second_belt_is_refused(tmp_path, text):
    belt = re.search(r"^\[belt\]\n(?:[^\[].*\n|\n)*", text, re.M).group(0)
    two = text.replace("[belt]\n", "[[belt]]\n") + "\n" + belt.replace("[belt]", "[[belt]]")
    message = _load_bad(tmp_path, two)
    assert "belt: a layout has exactly one belt" in message and "got 2" in message


def test_a_goal_inside_a_column_is_refused(tmp_path, text):
    # car 0 at p_b = 0 is centred at (-1.0, 2.5) in W; column C2 is at (2.4, -1.2)
    bad = _edit(_edit(text, "[goal_a]", "x_m", "3.4"), "[goal_a]", "y_m", "-3.7")
    message = _load_bad(tmp_path, bad)
    assert "goal_a: the robot footprint (1.03 x 0.57 m) at Goal-A" in message
    assert "intersects column 'C2'" in message
    # beside the car but overlapping it
    message = _load_bad(tmp_path, _edit(text, "[goal_b]", "y_m", "1.2"))
    assert "goal_b:" in message and "intersects car 0" in message
    # off the belt on the far side
    message = _load_bad(tmp_path, _edit(text, "[goal_b]", "y_m", "2.3"))
    assert "goal_b:" in message and "expected Goal-B on the belt" in message


def test_start_on_the_belt_or_in_a_wall_is_refused(tmp_path, text):
    message = _load_bad(tmp_path, _edit(text, "[start]", "y_m", "1.0"))
    assert "start: the robot footprint" in message
    assert "expected Start wholly on the static floor" in message
    message = _load_bad(tmp_path, _edit(text, "[start]", "y_m", "-4.6"))
    assert "start:" in message and "intersects wall segment 1" in message
    message = _load_bad(tmp_path, _edit(text, "[start]", "x_m", "-1.9"))
    assert "start:" in message and "intersects table 'work-table'" in message


def test_obstacles_on_the_belt_and_human_goals_in_obstacles_are_refused(tmp_path, text):
    message = _load_bad(tmp_path, _edit(text, "[[columns]]", "y_m", "0.1"))
    assert "columns[0]: column 'C1' overlaps the belt" in message
    message = _load_bad(tmp_path, _edit(text, "[[human_goals]]", "y_m", "-2.8", nth=1))
    assert "human_goals[1]: human goal 'table'" in message and "inside table" in message


def test_readme_documents_every_key():
    readme = (default_layout_path().parent / "README.md").read_text()
    keys = set(re.findall(r"^([a-z_]+) =", default_layout_path().read_text(), re.M))
    keys |= {"t_s", "ramp_s", "kind", "speed_changes"}
    assert {k for k in keys if f"`{k}`" not in readme} == set()
