"""Time-indexed occupancy: body and uncertainty on the grid, the sweep, safe intervals."""

import math

import numpy as np
import pytest

from humans.occupancy import (
    OccupancyConfig,
    TimedOccupancy,
    occupancy_from_prediction,
    occupancy_from_predictions,
)
from humans.prediction.base import Prediction, prediction_times
from navstack.errors import ConfigError

CELL_M = 0.05
ORIGIN_M = (-1.0, -1.1)
SHAPE = (44, 40)               # rows along y, cols along x: x -1.0..1.0, y -1.1..1.1
NOT_ON_A_CELL_M = (0.0131, -0.0217)
STILL = np.zeros((2, 2))
DEFAULTS = OccupancyConfig()


def _centres(origin_m=ORIGIN_M, shape=SHAPE) -> np.ndarray:
    """Cell centres (rows, cols, 2) in m."""
    rows, cols = np.mgrid[0:shape[0], 0:shape[1]]
    return np.asarray(origin_m) + (np.stack([cols, rows], axis=-1) + 0.5) * CELL_M


def _standing(position_m, cov_m2=STILL, times_s=(0.1, 0.2, 0.3)) -> Prediction:
    t = np.asarray(times_s)
    return Prediction(t, np.tile(position_m, (len(t), 1)), np.tile(cov_m2, (len(t), 1, 1)))


def _build(prediction, config=DEFAULTS, **kwargs) -> TimedOccupancy:
    return occupancy_from_prediction(prediction, ORIGIN_M, SHAPE, CELL_M, config, **kwargs)


def _rotation(angle_rad: float) -> np.ndarray:
    return np.array([[math.cos(angle_rad), -math.sin(angle_rad)],
                     [math.sin(angle_rad), math.cos(angle_rad)]])


def _distance_to_ellipse(points_m, centre_m, axes, semi_m, samples=4000) -> np.ndarray:
    """Brute force: 0 inside the ellipse, else the distance to its densely sampled outline."""
    local = (points_m - centre_m) @ axes                       # principal coordinates
    inside = ((local / semi_m) ** 2).sum(axis=-1) <= 1.0
    theta = np.linspace(0.0, 2.0 * math.pi, samples, endpoint=False)
    outline = np.stack([semi_m[0] * np.cos(theta), semi_m[1] * np.sin(theta)], axis=-1)
    flat = local.reshape(-1, 2)
    nearest = np.sqrt(((flat[:, None, :] - outline[None]) ** 2).sum(axis=-1)).min(axis=1)
    return np.where(inside, 0.0, nearest.reshape(local.shape[:-1]))


def test_standing_still_without_uncertainty_the_body_covers_the_centres_within_its_radius():
    occupancy = _build(_standing(NOT_ON_A_CELL_M))
    inside = np.hypot(*(_centres() - NOT_ON_A_CELL_M).transpose(2, 0, 1)) <= 0.25
    assert occupancy.n_steps == 3
    for step in occupancy.occupied:
        assert (step == inside).all()
    assert 70 < inside.sum() < 90                          # ~ pi r^2 / s^2 = 78.5 cells


def test_the_boundary_counts_as_inside():
    # centred on a cell with r = 5 cells: the Gauss circle count N(5) = 81 lattice points
    centre = _centres()[20, 20]
    occupancy = _build(_standing(centre))
    assert occupancy.occupied[0].sum() == 81


@pytest.mark.parametrize(("gap_m", "occupied"), [(1e-5, False), (-1e-5, True)])
def test_the_boundary_is_exact_between_the_bounding_polygons_normals(gap_m, occupied):
    # half-way between two of the polygons' evenly spaced normals, where they differ most
    # from the disc (~0.07 mm at r = 0.25 m): a centre 10 um outside is free, inside is not
    direction = math.pi / 128
    row, col = 22, 30
    person = _centres()[row, col] - (0.25 + gap_m) * np.array([math.cos(direction),
                                                               math.sin(direction)])
    assert _build(_standing(person)).occupied[0, row, col] == occupied


def test_isotropic_uncertainty_widens_the_body_by_n_sigma():
    sigma = 0.1
    occupancy = _build(_standing(NOT_ON_A_CELL_M, sigma**2 * np.eye(2)))
    distance = np.hypot(*(_centres() - NOT_ON_A_CELL_M).transpose(2, 0, 1))
    assert (occupancy.occupied[0] == (distance <= 0.25 + 2.0 * sigma)).all()
    wider = _build(_standing(NOT_ON_A_CELL_M, sigma**2 * np.eye(2)), OccupancyConfig(n_sigma=3.0))
    assert (wider.occupied[0] == (distance <= 0.25 + 3.0 * sigma)).all()


def test_a_rotated_anisotropic_ellipse_is_the_minkowski_sum_of_ellipse_and_body():
    sigma = np.array([0.3, 0.06])
    axes = _rotation(math.radians(30.0))
    cov = axes @ np.diag(sigma**2) @ axes.T
    occupancy = _build(_standing(NOT_ON_A_CELL_M, cov))
    distance = _distance_to_ellipse(_centres(), NOT_ON_A_CELL_M, axes, 2.0 * sigma)
    assert not (np.abs(distance - 0.25) < 1e-5).any()     # no centre on the fence
    assert (occupancy.occupied[0] == (distance <= 0.25)).all()
    # it holds the ellipse with semi-axes r + n sigma_i, which is exact along the axes only
    local = (_centres() - NOT_ON_A_CELL_M) @ axes
    inner = ((local / (0.25 + 2.0 * sigma)) ** 2).sum(axis=-1) <= 1.0
    assert (occupancy.occupied[0] >= inner).all()
    assert occupancy.occupied[0].sum() > inner.sum() + 5


def test_max_sigma_caps_the_inflation_per_axis():
    capped = OccupancyConfig(max_sigma_m=0.1)
    cov = np.diag([1.0**2, 0.05**2])
    occupancy = _build(_standing(NOT_ON_A_CELL_M, cov), capped)
    same = _build(_standing(NOT_ON_A_CELL_M, np.diag([0.1**2, 0.05**2])))
    assert (occupancy.occupied == same.occupied).all()
    assert not (occupancy.occupied == _build(_standing(NOT_ON_A_CELL_M, cov)).occupied).all()


def test_a_fast_walker_leaves_no_gap_along_its_path():
    # 2 m/s at 0.5 s steps: 1 m, four body radii, between predicted positions
    t = prediction_times(1.0, 0.5)
    start, velocity = np.array([-0.9, -0.3]), np.array([2.0 * 0.8, 2.0 * 0.6])
    walk = Prediction(t, start + t[:, None] * velocity, np.zeros((len(t), 2, 2)))
    occupancy = _build(walk)
    assert occupancy.n_steps == 2
    centres = _centres()
    for time_s in np.arange(0.0, occupancy.edges_s[-1], 0.01):
        position = start + time_s * velocity               # the edges extrapolate linearly
        near = np.hypot(*(centres - position).transpose(2, 0, 1)) <= 0.25 - 1e-9
        assert (occupancy.occupied_at(time_s) >= near).all(), time_s


def test_each_step_holds_the_capsule_swept_during_its_interval():
    # along a row, with the body's top exactly on the centres of row 30: its flat side
    row, speed = 30, 1.3
    y = _centres()[row, 0, 1] - 0.25
    t = prediction_times(1.0, 0.25)
    walk = Prediction(t, np.stack([-0.7 + speed * t, np.full(len(t), y)], axis=1),
                      np.zeros((len(t), 2, 2)))
    occupancy = _build(walk)
    centres = _centres()
    for k, step in enumerate(occupancy.occupied):
        start, end = -0.7 + speed * occupancy.edges_s[k], -0.7 + speed * occupancy.edges_s[k + 1]
        along = np.clip(centres[..., 0], start, end)
        capsule = np.hypot(centres[..., 0] - along, centres[..., 1] - y) <= 0.25 + 1e-9
        assert (step == capsule).all(), k
        assert step[row].sum() == capsule[row].sum() > 0


def test_the_steps_own_half_a_step_on_either_side_and_the_first_reaches_back_to_now():
    occupancy = _build(_standing(NOT_ON_A_CELL_M, times_s=prediction_times(10.0, 0.1)),
                       t0_s=5.0)
    assert occupancy.n_steps == 100
    assert occupancy.edges_s[0] == pytest.approx(5.0)
    assert occupancy.edges_s[1] == pytest.approx(5.15)
    assert occupancy.edges_s[-1] == pytest.approx(15.05)
    assert list(occupancy.step_of([4.99, 5.0, 5.15, 15.049, 15.05])) == [-1, 0, 1, 99, -1]


def test_a_cell_crossed_once_has_two_safe_intervals_around_the_crossing():
    speed, start_x, radius = 0.8, -0.9, 0.25
    t = prediction_times(3.0, 0.1)
    row, col = 21, 25
    x_c, y_c = _centres()[row, col]
    walk = Prediction(t, np.stack([start_x + speed * t, np.full(len(t), y_c)], axis=1),
                      np.zeros((len(t), 2, 2)))
    intervals = _build(walk, t0_s=2.0).free_intervals((row, col))
    t_in, t_out = 2.0 + (x_c - radius - start_x) / speed, 2.0 + (x_c + radius - start_x) / speed
    assert len(intervals) == 2
    (first_start, first_end), (second_start, second_end) = intervals
    assert first_start == pytest.approx(2.0) and second_end == math.inf
    assert t_in - 0.1 <= first_end <= t_in                 # conservative, within one step
    assert t_out <= second_start <= t_out + 0.1


def test_free_intervals_of_cells_never_reached_or_always_covered():
    occupancy = _build(_standing(NOT_ON_A_CELL_M))
    assert occupancy.free_intervals((0, 0)) == [(0.0, math.inf)]
    centre = occupancy.shape[0] // 2, occupancy.shape[1] // 2
    assert occupancy.free_intervals(centre) == [(pytest.approx(0.35), math.inf)]


def test_is_free_is_vectorised_over_cells_and_times():
    occupancy = _build(_standing(NOT_ON_A_CELL_M))
    centre, corner = (22, 20), (0, 0)
    free = occupancy.is_free([centre, corner, centre, centre], [0.1, 0.1, 0.35, -1.0])
    assert free.tolist() == [False, True, True, True]      # after the horizon, before now
    assert occupancy.is_free(centre, [0.0, 0.2, 0.4]).tolist() == [False, False, True]
    assert not occupancy.occupied.flags.writeable


def test_the_union_of_two_people_is_occupied_by_either():
    first = _standing((-0.5, 0.0))
    second = _standing((0.4, 0.3), 0.05**2 * np.eye(2))
    both = occupancy_from_predictions([first, second], ORIGIN_M, SHAPE, CELL_M)
    expected = _build(first).occupied | _build(second).occupied
    assert (both.occupied == expected).all()
    assert both.occupied[0].sum() > _build(first).occupied[0].sum()
    empty = occupancy_from_predictions([], ORIGIN_M, SHAPE, CELL_M)
    assert empty.n_steps == 0 and empty.is_free((22, 20), 0.1)


def test_the_union_of_occupancies_on_different_clocks_merges_their_steps():
    early = _build(_standing((-0.5, 0.0)))                        # [0, 0.35)
    late = _build(_standing((0.4, 0.3), times_s=(0.2, 0.4)), t0_s=0.25)    # [0.25, 0.75)
    both = early.union(late)
    cells = np.array([(22, 10), (28, 28), (0, 0)])
    for time_s in np.arange(-0.1, 0.9, 0.01):
        expected = early.is_free(cells, time_s) & late.is_free(cells, time_s)
        assert (both.is_free(cells, time_s) == expected).all(), time_s


@pytest.mark.parametrize(("field", "value"), [("person_radius_m", -0.1),
                                              ("person_radius_m", 0.0), ("n_sigma", -1.0),
                                              ("max_sigma_m", -0.5)])
def test_bad_config_values_are_config_errors_naming_the_field(field, value):
    with pytest.raises(ConfigError, match=field):
        OccupancyConfig(**{field: value})


@pytest.mark.parametrize(("grid", "field"), [
    (((0.0,), (10, 10), 0.05), "origin_m"),
    (((0.0, 0.0), (0, 10), 0.05), "shape"),
    (((0.0, 0.0), (10, 10, 1), 0.05), "shape"),
    (((0.0, 0.0), (10, 10), 0.0), "resolution_m"),
])
def test_bad_grids_raise_naming_the_argument(grid, field):
    with pytest.raises(ValueError, match=field):
        occupancy_from_prediction(_standing((0.0, 0.0)), *grid)


def test_bad_predictions_and_occupancies_raise_naming_the_field():
    with pytest.raises(ValueError, match="cov_m2"):
        _build(_standing((0.0, 0.0), np.array([[0.01, 0.0], [0.0, -0.01]])))
    with pytest.raises(ValueError, match="t_s"):
        _build(_standing((0.0, 0.0), times_s=(-0.1, 0.1)))
    with pytest.raises(ValueError, match="means"):
        Prediction(np.array([0.1, 0.2]), np.zeros((3, 2)), np.zeros((2, 2, 2)))
    with pytest.raises(ValueError, match="edges_s"):
        TimedOccupancy(np.array([0.0, 0.1]), ORIGIN_M, CELL_M, np.zeros((2, *SHAPE), bool))
    occupancy = _build(_standing((0.0, 0.0)))
    other = occupancy_from_prediction(_standing((0.0, 0.0)), ORIGIN_M, (10, 10), CELL_M)
    with pytest.raises(ValueError, match="other"):
        occupancy.union(other)
    with pytest.raises(ValueError, match="cells"):
        occupancy.is_free((SHAPE[0], 0), 0.1)
    with pytest.raises(ValueError, match="cell"):
        occupancy.free_intervals((-1, 0))


def test_the_occupancy_lies_on_the_grid_frame_the_costmap_uses():
    from navstack.planning.costmap import Costmap, CostmapConfig

    occupancy = TimedOccupancy(np.array([0.0, 1.0]), (-2.0, 1.0), 0.1,
                               np.zeros((1, 40, 60), dtype=bool))
    assert occupancy.grid == Costmap((-2.0, 1.0), (40, 60), CostmapConfig(resolution_m=0.1)).grid


# --------------------------------------------------------------------------- the SIPP seam

def test_the_occupancy_is_the_safe_intervals_a_timed_planner_consumes():
    from navstack.planning.timed import SafeIntervals, SteppedOccupancy

    occupancy = _build(_standing(NOT_ON_A_CELL_M))
    intervals: SafeIntervals = occupancy                  # and structurally, for a type checker
    assert isinstance(intervals, SafeIntervals)
    assert isinstance(occupancy, SteppedOccupancy)


class _CellByCell:
    """The occupancy seen through the SafeIntervals protocol only."""

    def __init__(self, occupancy: TimedOccupancy) -> None:
        self.grid, self._occupancy = occupancy.grid, occupancy

    def free_intervals(self, cell):
        return self._occupancy.free_intervals(cell)

    def is_free(self, cells, t_s):
        return self._occupancy.is_free(cells, t_s)


def _crossing_walker(t0_s: float = 0.0) -> TimedOccupancy:
    """A person walking up across y = 0 at 1 m/s, on it at t0 + 1 s, 3 s ahead at 0.1 s."""
    t = prediction_times(3.0, 0.1)
    mean = np.stack([np.full(len(t), 0.02), -1.0 + 1.0 * t], axis=1)
    cov = (0.02 + 0.03 * t)[:, None, None] ** 2 * np.eye(2)
    return _build(Prediction(t, mean, cov), t0_s=t0_s)


def test_the_planner_reads_the_same_intervals_from_the_steps_as_cell_by_cell():
    from navstack.planning.sipp import interval_table

    for occupancy in (_crossing_walker(2.5), _build(_standing(NOT_ON_A_CELL_M)),
                      occupancy_from_predictions([], ORIGIN_M, SHAPE, CELL_M)):
        fast, slow = interval_table(occupancy), interval_table(_CellByCell(occupancy))
        for a, b in zip(fast, slow, strict=True):
            assert np.array_equal(a, b)


def test_sipp_waits_for_a_walker_crossing_a_corridor_as_space_time_astar_does():
    from navstack.planning.costmap import Costmap, CostmapConfig
    from navstack.planning.primitives import MotionConfig
    from navstack.planning.sipp import SippConfig, SippPlanner
    from navstack.planning.timed import TimedGoal
    from tests.navstack.spacetime_astar import spacetime_astar

    costmap = Costmap(ORIGIN_M, SHAPE, CostmapConfig(resolution_m=CELL_M, inscribed_radius_m=0.0,
                                                     inflation_radius_m=0.0))
    costmap.occupied[[16, 27], :] = True                  # walls along y = -0.3 and +0.25 m
    costmap.inflate()
    occupancy = _crossing_walker()
    config = SippConfig(dt_s=0.05, motion=MotionConfig(max_speed_m_s=1.0))
    start_m, goal = (-0.8, 0.0), TimedGoal.fixed((0.8, 0.0), dwell_s=1.0)
    planner = SippPlanner(config)
    path = planner.plan(costmap, occupancy, start_m, 0.0, goal)
    oracle = spacetime_astar(costmap, occupancy, planner.primitives(CELL_M), start_m, 0.0, goal,
                             config.dt_s, 1.0)
    assert path.arrival_s == oracle.arrival_s
    assert path.arrival_s > 1.6 + 0.3                     # 1.6 m at 1 m/s, and a wait
    assert path.expansions < oracle.expansions / 5
    t = np.arange(0.0, path.end_s, 5e-4) + 1.7e-4
    xy = path.position_at(t)
    cells = np.floor((xy - np.asarray(ORIGIN_M)) / CELL_M).astype(int)[:, ::-1]
    assert occupancy.is_free(cells, t).all()
    assert not (costmap.cost[cells[:, 0], cells[:, 1]] >= 1.0).any()
