"""The grid frame shared by the costmap and the time-indexed occupancy."""

import numpy as np
import pytest

from navstack.planning.costmap import Costmap, CostmapConfig
from navstack.planning.grid import GridFrame


def test_cells_and_centres_round_trip_and_agree_with_the_costmap():
    costmap = Costmap((-2.0, 1.0), (40, 60), CostmapConfig(resolution_m=0.1))
    grid = costmap.grid
    assert grid == GridFrame((-2.0, 1.0), 0.1, (40, 60))
    rng = np.random.default_rng(0)
    for point in rng.uniform((-2.0, 1.0), (4.0, 5.0), (200, 2)):
        cell = grid.cell_of(point)
        assert cell == costmap.cell_of(point) and grid.contains(cell)
        assert np.allclose(grid.centre_of(cell), costmap.centre_of(cell))
        assert np.all(np.abs(grid.centre_of(cell) - point) <= 0.05 + 1e-12)
    assert not grid.contains(grid.cell_of((-2.01, 1.5))) and not grid.contains((40, 0))


@pytest.mark.parametrize("args", [((0.0, np.nan), 0.1, (2, 2)), ((0.0, 0.0), 0.0, (2, 2)),
                                  ((0.0, 0.0), 0.1, (0, 2))])
def test_a_degenerate_frame_is_refused(args):
    with pytest.raises(ValueError):
        GridFrame(*args)
