"""Config bounds of the robot's software: out-of-model values and inverted pairs are refused.

The table-driven check that every numeric parameter of every config has both bounds, and the
shipped files, are in tests/hrc/test_hrc_config_bounds.py (it imports all three packages).
"""

import numpy as np
import pytest

from navstack.config import from_table
from navstack.errors import ConfigError
from navstack.executive import ExecutiveConfig
from navstack.planning.costmap import CostmapConfig
from navstack.planning.ompl_planner import OmplConfig
from navstack.robot import SwerveGeometry
from navstack.sensing.belt_edge import EdgeDetectorConfig
from navstack.steering import PDConfig, pd_rates
from navstack.tracking import TrackerConfig


def test_departure_point_must_lie_before_the_station_exit():
    assert ExecutiveConfig(depart_car_x_b_m=5.9, station_exit_x_b_m=6.0).depart_car_x_b_m == 5.9
    for depart in (6.0, 7.0):
        with pytest.raises(ConfigError, match=r"^depart_car_x_b_m: expected < "
                                              r"station_exit_x_b_m \(6 m.*got " + f"{depart:g}"):
            ExecutiveConfig(depart_car_x_b_m=depart)
    with pytest.raises(ConfigError) as err:
        from_table(ExecutiveConfig, {"depart_car_x_b_m": 1.0, "station_exit_x_b_m": -1.0},
                   "exec.toml")
    assert str(err.value).startswith("exec.toml: depart_car_x_b_m")
    assert "station_exit_x_b_m" in str(err.value)


def test_x_b_positions_are_within_100_m_of_the_station():
    ExecutiveConfig(depart_car_x_b_m=-100.0, station_exit_x_b_m=100.0)
    with pytest.raises(ConfigError, match=r"station_exit_x_b_m: expected .*<= 100"):
        ExecutiveConfig(station_exit_x_b_m=150.0)


def test_inflation_must_reach_beyond_the_inscribed_radius():
    assert CostmapConfig(inscribed_radius_m=0.5, inflation_radius_m=0.5).inflation_radius_m == 0.5
    with pytest.raises(ConfigError, match=r"inflation_radius_m: expected >= inscribed_radius_m "
                                          r"\(0.5 m\), got 0.4"):
        CostmapConfig(inscribed_radius_m=0.5, inflation_radius_m=0.4)


def test_robot_speeds_are_bounded_to_an_amr_among_people():
    assert SwerveGeometry(max_speed_m_s=3.0).max_speed_m_s == 3.0
    with pytest.raises(ConfigError, match=r"^max_speed_m_s: expected a number > 0 <= 3 in m/s, "
                                          r"got 5"):
        SwerveGeometry(max_speed_m_s=5.0)
    with pytest.raises(ConfigError, match="max_yaw_rate_rad_s"):
        TrackerConfig(max_yaw_rate_rad_s=20.0)
    with pytest.raises(ConfigError, match=r"wheel_positions_m\[0\]\[0\]"):
        SwerveGeometry(wheel_positions_m=((2.0, 0.2), (0.4, -0.2), (-0.4, 0.2), (-0.4, -0.2)))


def _pd_error_after(kd: float, cycles: int, kp: float = 25.0, dt_s: float = 0.01) -> float:
    """The angle error (rad) of the PD loop on an ideal steering axis (angle += rate dt)."""
    target, angle, last = np.zeros(1), np.array([0.1]), np.zeros(1)
    for k in range(cycles):
        rate, last = pd_rates(target, angle, last, k > 0, kp, kd, dt_s)
        angle = angle + rate * dt_s
    return float(abs(angle[0]))


def test_pd_derivative_gain_stays_below_the_one_at_which_the_loop_diverges():
    # the discrete loop's poles multiply to -kd: with kd >= 1 it diverges however small kp is
    # (SimulationConfig checks the full condition kd + kp dt / 2 < 1 at its control rate)
    assert _pd_error_after(0.5, 4000, kp=1.0) < 1e-6
    assert _pd_error_after(1.0, 4000, kp=1.0) > 1.0
    assert PDConfig(kd=0.99).kd == 0.99
    with pytest.raises(ConfigError, match=r"^kd: expected a number >= 0 < 1, got 1"):
        PDConfig(kd=1.0)
    with pytest.raises(ConfigError, match="kp"):
        PDConfig(kp=250.0)                      # kp dt = 2.5 at 100 Hz


def test_canny_thresholds_stay_within_an_8_bit_sobel_gradient():
    assert EdgeDetectorConfig(canny_low=1000.0, canny_high=1443.0).canny_high == 1443.0
    with pytest.raises(ConfigError, match="canny_high"):
        EdgeDetectorConfig(canny_high=2000.0)


def test_ompl_seed_is_positive_and_below_2_to_the_63():
    assert OmplConfig(seed=2**62).seed == 2**62
    for seed in (0, 2**63):
        with pytest.raises(ConfigError, match="seed"):
            OmplConfig(seed=seed)
