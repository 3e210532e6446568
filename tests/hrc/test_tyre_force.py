"""The per-wheel tyre force of the world's substeps is the vectorised law, bit for bit."""

import math

import numpy as np
import pytest

from hrc.world.tyres import (
    TyreConfig,
    saturated_force,
    tyre_force,
    tyre_forces,
)


def test_tyre_force_is_tyre_forces_of_one_wheel():
    config = TyreConfig()
    rng = np.random.default_rng(4)
    slip = np.concatenate([rng.normal(0.0, 0.01, (300, 2)), rng.normal(0.0, 1.0, (300, 2)),
                           [[0.0, 0.0]]])
    load = 294.3
    expected = tyre_forces(slip, np.full(len(slip), load), config)
    forces = [tyre_force(sx, sy, load, config) for sx, sy in slip.tolist()]
    np.testing.assert_array_equal(np.array(forces), expected)


def test_tyre_force_is_linear_then_saturates():
    config = TyreConfig(slip_stiffness_n_s_m=2500.0, friction_coefficient=0.8)
    assert tyre_force(0.01, 0.0, 294.3, config) == pytest.approx((-25.0, 0.0))
    fx, fy = tyre_force(1.0, 1.0, 294.3, config)
    assert math.hypot(fx, fy) == pytest.approx(0.8 * 294.3)
    assert fx == pytest.approx(fy) and fx < 0.0


def _law_reference(slip_x: float, slip_y: float, load: float,
                   config: TyreConfig) -> tuple[float, float]:
    """The law as the module's docstring writes it, step by step."""
    fx, fy = -config.slip_stiffness_n_s_m * slip_x, -config.slip_stiffness_n_s_m * slip_y
    limit = config.friction_coefficient * load
    magnitude = math.sqrt(fx * fx + fy * fy)
    if magnitude > limit:
        scale = limit / max(magnitude, 1e-12)
        fx, fy = fx * scale, fy * scale
    return fx, fy


def test_every_form_of_the_law_gives_the_same_floats():
    config = TyreConfig()
    rng = np.random.default_rng(5)
    slip = np.concatenate([rng.normal(0.0, 0.01, (300, 2)), rng.normal(0.0, 1.0, (300, 2)),
                           [[0.0, 0.0]]]).tolist()
    load = 294.3
    expected = [_law_reference(sx, sy, load, config) for sx, sy in slip]
    limit = config.friction_coefficient * load
    assert [saturated_force(sx, sy, config.slip_stiffness_n_s_m, limit)
            for sx, sy in slip] == expected
    assert [tyre_force(sx, sy, load, config) for sx, sy in slip] == expected
