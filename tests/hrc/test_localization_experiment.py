"""Acceptance of the localization experiment: the EKF through a belt stop, and Eq. 4."""

from functools import cache

from hrc.experiments.localization import LocalizationSpec, nees_band, run_localization
from tests.hrc.cached_runs import crossing, hold


@cache
def localization(**kwargs) -> dict:
    return run_localization(LocalizationSpec(**kwargs))["metrics"]


def test_ekf_localizes_the_robot_and_tracks_the_car_through_a_belt_stop():
    m = localization()
    assert m["duration_s"] > 32.0 + 3.0          # the stop and the restart ramp happened
    assert m["position_rmse_m"] <= 0.03
    assert m["heading_rmse_rad"] <= 0.0175
    assert m["car_position_rmse_m"] <= 0.03


def test_ekf_is_consistent():
    m = localization()
    low, high = m["nees_band_95"]
    assert m["nees_dof"] == 4
    assert low <= m["mean_nees"] <= high


def test_without_rectification_the_error_on_the_belt_grows():
    rectified, blind = localization(), localization(rectification=False)
    assert blind["position_rmse_on_belt_m"] > 10 * rectified["position_rmse_on_belt_m"]


def test_nees_band_matches_the_chi_square_table():
    low, high = nees_band(1, dof=4)
    assert abs(low - 0.4844) < 1e-3 and abs(high - 11.1433) < 1e-3   # chi2(4) 2.5 %, 97.5 %


def test_crossing_and_hold_pass_with_ekf_localization_and_sensed_belt():
    assert crossing(localization="ekf", sensing="sensed")["max_deviation_m"] < 0.04
    assert hold(localization="ekf", sensing="sensed", duration_s=30.0)["mean_deviation_m"] < 0.02
