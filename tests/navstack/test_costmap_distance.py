"""costmap.distance_cells against scipy.ndimage.distance_transform_edt: the same floats, bit
for bit, on random and blocky grids and at the edge cases; with no blocked cell at all the
distance is inf (scipy would measure to a cell off the grid)."""

import math

import numpy as np
import pytest
from scipy import ndimage

from navstack.planning.costmap import distance_cells, footprint_dilation


def _assert_as_scipy(free: np.ndarray) -> None:
    if free.all():
        assert distance_cells(free).shape == free.shape
        assert (distance_cells(free) == math.inf).all()
    else:
        assert np.array_equal(distance_cells(free), ndimage.distance_transform_edt(free))


@pytest.mark.parametrize("seed", range(30))
def test_same_floats_as_scipy(seed):
    rng = np.random.default_rng(seed)
    for _ in range(20):
        rows, cols = (int(n) for n in rng.integers(1, 260, size=2))
        blocked = rng.random((rows, cols)) < rng.choice([0.0005, 0.01, 0.1, 0.5, 0.95])
        if rng.random() < 0.5:          # blobs and rectangles, as dilated footprints make
            blocked = ndimage.maximum_filter(blocked, size=tuple(rng.integers(1, 15, 2)))
        _assert_as_scipy(~blocked)


def test_a_factory_like_window_is_exact():
    occupied = np.zeros((120, 120), bool)
    occupied[:, :3] = occupied[110:, :] = True                 # walls at the window's edge
    occupied[40:60, 70:72] = occupied[80, 20] = True           # a car edge, a laser return
    footprint = np.array([[0.45, 0.35], [-0.45, 0.35], [-0.45, -0.35], [0.45, -0.35]])
    for heading in (0.0, 0.3, 1.2):
        free = ~footprint_dilation(occupied, footprint, heading, 0.05)
        assert np.array_equal(distance_cells(free), ndimage.distance_transform_edt(free))


def test_one_blocked_cell_in_a_large_grid():
    free = np.ones((1500, 40), bool)
    free[1499, 0] = False
    _assert_as_scipy(free)
    assert distance_cells(free)[0, 39] == math.hypot(1499, 39)


@pytest.mark.parametrize("free", [np.ones((4, 5), bool), np.zeros((4, 5), bool),
                                  np.ones((0, 3), bool), np.ones((1, 1), bool),
                                  np.array([[True, False, True, True]]),
                                  np.array([[True], [True], [False]])])
def test_edge_cases(free):
    _assert_as_scipy(free)
