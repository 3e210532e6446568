"""The costmap's and the navigator's kernels and shortcuts (discs stamped round their seeds,
polygons skipped off the map and filled by runs, cached footprint cells, sliced window, the
distances to the cars) give the cells and floats of the plain versions, kept here as
references."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import ndimage

from navstack.planning.costmap import (
    Costmap,
    CostmapConfig,
    footprint_cells,
    footprint_dilation,
    rectangle_dilation,
)
from navstack.planning.navigator import (
    Navigator,
    NavigatorConfig,
    Obstacles,
    polygons_distance_m,
)
from navstack.robot import ROB_AT_WORK_3

CONFIG = CostmapConfig()


def _costmap(origin=(-1.0, -2.0), shape=(60, 80)) -> Costmap:
    return Costmap(origin, shape, CONFIG)


def _discs_on_the_whole_grid(costmap: Costmap, points: np.ndarray, radius_m: float) -> None:
    ij, inside = costmap.cells_of(points)
    if not inside.any():
        return
    seeds = np.zeros(costmap.shape, dtype=bool)
    seeds[ij[inside, 0], ij[inside, 1]] = True
    r = int(radius_m / costmap.config.resolution_m)
    di, dj = np.mgrid[-r:r + 1, -r:r + 1]
    costmap.occupied |= ndimage.binary_dilation(seeds, structure=di**2 + dj**2 <= r * r)


def _polygons_everywhere(costmap: Costmap, polygons: np.ndarray) -> None:
    _segments_plain(costmap, np.stack([polygons, np.roll(polygons, -1, axis=1)], axis=2))
    for poly in polygons:
        lower = np.array(costmap.cell_of(poly.min(axis=0))).clip(0, np.array(costmap.shape) - 1)
        upper = np.array(costmap.cell_of(poly.max(axis=0))).clip(0, np.array(costmap.shape) - 1)
        rows, cols = np.mgrid[lower[0]:upper[0] + 1, lower[1]:upper[1] + 1]
        centres = costmap.origin_m + (np.stack([cols, rows], axis=-1) + 0.5) * \
            costmap.config.resolution_m
        edges = np.roll(poly, -1, axis=0) - poly
        rel = centres[..., None, :] - poly
        inside = (edges[:, 0] * rel[..., 1] - edges[:, 1] * rel[..., 0] >= 0.0).all(axis=-1)
        costmap.occupied[rows[inside], cols[inside]] = True


def _rectangles(rng: np.random.Generator, n: int, spread_m: float) -> np.ndarray:
    """n rotated rectangles (n, 4, 2), counter-clockwise, centred anywhere in +-spread_m."""
    hl, hw = rng.uniform(0.05, 2.5, n), rng.uniform(0.02, 1.0, n)
    local = np.stack([np.stack([hl, hw], -1), np.stack([-hl, hw], -1),
                      np.stack([-hl, -hw], -1), np.stack([hl, -hw], -1)], axis=1)
    theta = rng.uniform(-math.pi, math.pi, n)
    c, s = np.cos(theta)[:, None], np.sin(theta)[:, None]
    x = c * local[..., 0] - s * local[..., 1]
    y = s * local[..., 0] + c * local[..., 1]
    return np.stack([x, y], -1) + rng.uniform(-spread_m, spread_m, (n, 1, 2))


@pytest.mark.parametrize("seed", range(6))
def test_discs_dilated_round_their_seeds_are_those_dilated_on_the_whole_grid(seed):
    rng = np.random.default_rng(seed)
    for radius_m in (0.0, 0.05, 0.3, 0.52):
        points = rng.uniform(-3.0, 5.0, (int(rng.integers(1, 12)), 2))   # some off the map
        expected, cropped = _costmap(), _costmap()
        expected.occupied[rng.random(expected.shape) < 0.05] = True
        cropped.occupied = expected.occupied.copy()
        _discs_on_the_whole_grid(expected, points, radius_m)
        cropped.mark_discs(points, radius_m)
        np.testing.assert_array_equal(cropped.occupied, expected.occupied)


@pytest.mark.parametrize("seed", range(6))
def test_polygons_skipped_off_the_map_and_filled_by_rows_mark_the_same_cells(seed):
    rng = np.random.default_rng(100 + seed)
    polygons = np.concatenate([_rectangles(rng, 12, 6.0),       # the map: x -1..3, y -2..1
                               _rectangles(rng, 2, 0.5) + np.array([1.0, -0.5])])
    expected, pruned = _costmap(), _costmap()
    _polygons_everywhere(expected, polygons)
    pruned.mark_polygons(polygons)
    np.testing.assert_array_equal(pruned.occupied, expected.occupied)
    assert expected.occupied.any()


def test_footprint_cells_are_cached_read_only_and_dilate_as_before():
    occupied = np.random.default_rng(7).random((50, 70)) < 0.02
    footprint = ROB_AT_WORK_3.footprint_r + 0.05 * np.sign(ROB_AT_WORK_3.footprint_r)
    for heading in (0.0, math.pi / 2, 0.3, -2.0):
        corners = footprint @ np.array([[math.cos(heading), math.sin(heading)],
                                        [-math.sin(heading), math.cos(heading)]])
        half = np.ceil(np.abs(corners).max(axis=0) / 0.05 - 0.5).astype(int)
        rows, cols = np.mgrid[-half[1]:half[1] + 1, -half[0]:half[0] + 1]
        rel = (np.stack([cols, rows], axis=-1) * 0.05)[..., None, :] - corners
        edges = np.roll(corners, -1, axis=0) - corners
        cross = edges[:, 0] * rel[..., 1] - edges[:, 1] * rel[..., 0]
        inside = (cross / np.linalg.norm(edges, axis=1) >= -0.25 * 0.1).all(axis=-1)
        key = tuple(map(tuple, footprint.tolist()))
        np.testing.assert_array_equal(footprint_cells(key, heading, 0.05), inside)
        assert footprint_cells(key, heading, 0.05) is footprint_cells(key, heading, 0.05)
        assert not footprint_cells(key, heading, 0.05).flags.writeable
        expected = ndimage.maximum_filter(occupied, size=inside.shape, mode="constant",
                                          cval=False) if inside.all() else \
            ndimage.binary_dilation(occupied, structure=inside)
        np.testing.assert_array_equal(footprint_dilation(occupied, footprint, heading, 0.05),
                                      expected)


def _navigator() -> Navigator:
    static = _costmap((-4.0, -3.0), (100, 160))
    static.occupied[:, :4] = static.occupied[40:48, 60:90] = True
    return Navigator(static, ROB_AT_WORK_3.footprint_r, NavigatorConfig(), math.pi / 2)


@pytest.mark.parametrize("robot", [(0.3, -0.2), (-3.9, -2.9), (3.9, 1.9), (-20.0, 0.0),
                                   (1.0, 40.0)])
def test_the_window_sliced_from_the_static_map_is_the_indexed_one(robot):
    navigator = _navigator()
    static, cell_m = navigator.static, navigator.config.costmap.resolution_m
    half = round(0.5 * navigator.config.window_m / cell_m)
    ci, cj = static.cell_of(robot)
    rows, cols = np.arange(ci - half, ci + half), np.arange(cj - half, cj + half)
    inside_r = (rows >= 0) & (rows < static.shape[0])
    inside_c = (cols >= 0) & (cols < static.shape[1])
    expected = np.ones((len(rows), len(cols)), dtype=bool)
    expected[np.ix_(inside_r, inside_c)] = static.occupied[np.ix_(rows[inside_r],
                                                                  cols[inside_c])]
    local = navigator.build_local(Obstacles(), robot)
    np.testing.assert_array_equal(local.occupied, expected)
    np.testing.assert_array_equal(local.origin_m,
                                  static.origin_m + np.array([cols[0], rows[0]]) * cell_m)


def _polygons_distance_plain(polygons: np.ndarray, points: np.ndarray) -> np.ndarray:
    a = polygons.reshape(-1, 2)
    ab = np.roll(polygons, -1, axis=1).reshape(-1, 2) - a
    rel = points[:, None, :] - a[None]
    t = np.clip(np.einsum("nek,ek->ne", rel, ab) / np.einsum("ek,ek->e", ab, ab), 0.0, 1.0)
    gap = rel - t[..., None] * ab
    return np.sqrt(np.einsum("nek,nek->ne", gap, gap)).min(axis=1)


@pytest.mark.parametrize("seed", range(5))
def test_returns_near_the_map_or_a_car_are_explained(seed):
    rng = np.random.default_rng(200 + seed)
    navigator = _navigator()
    cars = _rectangles(rng, 6, 8.0)
    points = np.concatenate([rng.uniform(-4.0, 4.0, (150, 2)),
                             cars.reshape(-1, 2) + rng.normal(0.0, 0.1, (24, 2))])
    distance = polygons_distance_m(cars, points)
    np.testing.assert_allclose(distance, _polygons_distance_plain(cars, points), rtol=0.0,
                               atol=1e-12)
    ij, inside = navigator.static.cells_of(points)
    unexplained = inside.copy()
    unexplained[inside] = ~navigator._static_known[ij[inside, 0], ij[inside, 1]]
    unexplained &= distance > navigator.config.explained_within_m
    np.testing.assert_array_equal(navigator._unexplained(points, cars), points[unexplained])
    assert 0 < unexplained.sum() < inside.sum()
    no_cars = np.zeros((0, 4, 2))
    np.testing.assert_array_equal(navigator._unexplained(points, no_cars),
                                  points[inside & ~navigator._static_known[ij[:, 0].clip(0, 99),
                                                                           ij[:, 1].clip(0, 159)]])


def test_a_polygon_with_nan_is_refused_not_skipped():
    square = np.array([[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [math.nan, 1.0]]])
    with pytest.raises(ValueError, match="polygons_m: expected finite corners"):
        _costmap().mark_polygons(square)


def test_rectangle_dilation_equals_scipys_maximum_filter():
    rng = np.random.default_rng(21)
    for _ in range(200):
        size = tuple(int(n) for n in rng.integers(1, 30, 2))
        occupied = rng.random(tuple(rng.integers(1, 130, 2))) < rng.choice([0.001, 0.01, 0.1])
        former = ndimage.maximum_filter(occupied, size=size, mode="constant", cval=False)
        dilated = rectangle_dilation(occupied, size)
        assert dilated.dtype == bool and np.array_equal(dilated, former)


def _segments_plain(costmap: Costmap, segments: np.ndarray) -> None:
    segments = segments.reshape(-1, 2, 2)
    a, d = segments[:, 0], segments[:, 1] - segments[:, 0]
    steps = np.maximum(2, np.ceil(np.hypot(d[:, 0], d[:, 1])
                                  / (0.5 * costmap.config.resolution_m)).astype(int) + 1)
    owner = np.repeat(np.arange(len(segments)), steps)
    fraction = (np.arange(len(owner)) - (np.cumsum(steps) - steps)[owner]) / (steps[owner] - 1)
    ij, inside = costmap.cells_of(a[owner] + fraction[:, None] * d[owner])
    costmap.occupied[ij[inside, 0], ij[inside, 1]] = True


@pytest.mark.parametrize("seed", range(4))
def test_segments_and_points_mark_the_cells_of_their_samples(seed):
    rng = np.random.default_rng(300 + seed)
    segments = rng.uniform(-3.0, 5.0, (20, 2, 2))                 # some off the map
    segments[0, 1] = segments[0, 0]                                 # and one of length 0
    expected, marked = _costmap(), _costmap()
    _segments_plain(expected, segments)
    marked.mark_segments(segments)
    np.testing.assert_array_equal(marked.occupied, expected.occupied)
    points = np.concatenate([rng.uniform(-3.0, 5.0, (50, 2)), [[math.nan, 0.0]]])
    ij, inside = expected.cells_of(points[:-1])
    expected.occupied[ij[inside, 0], ij[inside, 1]] = True
    marked.mark_points(points)
    np.testing.assert_array_equal(marked.occupied, expected.occupied)


def test_clearance_is_scipys_bilinear_interpolation_and_the_window_is_used_inside():
    navigator = _navigator()
    navigator.plan((0.0, -2.0), (2.0, 1.5), np.zeros(2), Obstacles(), math.pi / 2)
    local, world = navigator.local_map, navigator.global_map
    rng = np.random.default_rng(5)
    points = np.concatenate([rng.uniform(-5.0, 5.0, (4000, 2)),
                             local.origin_m + 0.025 + 0.05 * rng.integers(0, 120, (50, 2))])

    def plain(costmap: Costmap, p: np.ndarray) -> np.ndarray:
        ji = (p - costmap.origin_m) / costmap.config.resolution_m - 0.5
        return ndimage.map_coordinates(costmap.clearance_grid, ji[:, ::-1].T, order=1,
                                       mode="constant", cval=0.0)
    np.testing.assert_allclose(world.clearance_at(points), plain(world, points), rtol=0.0,
                               atol=1e-12)
    lower = local.origin_m + 0.5
    upper = local.origin_m + np.array(local.shape[::-1]) * 0.05 - 0.5
    inside = ((points >= lower) & (points <= upper)).all(axis=1)
    expected = np.where(inside, plain(local, points), plain(world, points))
    assert 0 < inside.sum() < len(points)
    np.testing.assert_allclose(navigator.clearance_m(points), expected, rtol=0.0, atol=1e-12)
