"""Experiment: localize the robot and track the cars while driving on and off the belt.

On the default workstation layout (:mod:`hrc.layout`, Fig. 2) the robot drives from Start onto
the belt beside the passing car, waits, and returns, twice, while the belt stops and restarts.
The EKF (:mod:`navstack.localization`) localizes it from rectified odometry and laser
features and tracks the belt position p_b, hence every car (Eq. 2). Errors are against the
simulator's truth; NEES is sampled once per second (so samples are roughly independent) and
its mean is compared with the two-sided 95 % chi-square band for that many samples of 4 dof.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

from hrc.experiments.closed_loop import RunSpec, SimulationConfig, simulate
from hrc.layout import Layout, default_layout_path, load_layout
from navstack.geometry import wrap_angle
from navstack.localization import DOF
from navstack.surface import SpeedSchedule
from navstack.tracking import WaypointPath

NEES_SAMPLE_PERIOD_S = 1.0


@dataclass(frozen=True)
class LocalizationSpec(RunSpec):
    belt_speed_m_s: float = 0.0789
    speed_m_s: float = 0.3
    round_trips: int = 2
    dwell_s: float = 6.0
    on_belt_y_m: float = 0.8
    belt_stop_at_s: float = 20.0
    belt_restart_at_s: float = 32.0
    belt_start_ramp_s: float = 3.0
    layout_path: str = ""          # "" = the default workstation


def localization_layout(spec: LocalizationSpec) -> Layout:
    """The layout with this run's belt schedule (the cars ride the same belt)."""
    layout = load_layout(spec.layout_path or default_layout_path())
    schedule = SpeedSchedule.stop_and_restart(spec.belt_speed_m_s, spec.belt_stop_at_s,
                                              spec.belt_restart_at_s,
                                              start_ramp_s=spec.belt_start_ramp_s)
    return layout.with_speed(schedule)


def localization_path(layout: Layout, spec: LocalizationSpec) -> WaypointPath:
    start = layout.start_w
    on_belt = layout.belt.frame_w.transform([start.x - layout.belt.frame_w.x, spec.on_belt_y_m])
    legs = [(float(on_belt[0]), float(on_belt[1])), (start.x, start.y)] * spec.round_trips
    return WaypointPath(start, tuple(legs), spec.speed_m_s, dwell_s=spec.dwell_s, t_start_s=1.0)


def run_localization(spec: LocalizationSpec, config: SimulationConfig | None = None) -> dict:
    config = config or SimulationConfig()
    layout = localization_layout(spec)
    path = localization_path(layout, spec)
    log = simulate(path, layout.surface(), path.start_w, path.duration_s + 2.0, config, spec,
                   initial_steer_rad=np.zeros(4), environment=layout)
    return {"metrics": localization_metrics(log, layout, spec), "log": log, "path": path,
            "layout": layout}


def nees_band(samples: int, dof: int = DOF, probability: float = 0.95) -> tuple[float, float]:
    """Two-sided band for the mean of ``samples`` independent chi^2(dof) values."""
    tail = 0.5 * (1.0 - probability)
    low, high = stats.chi2.ppf([tail, 1.0 - tail], dof * samples) / samples
    return float(low), float(high)


def localization_metrics(log: dict, layout: Layout, spec: LocalizationSpec) -> dict:
    if "ekf_state" not in log:
        raise ValueError("localization metrics need the EKF (localization = 'ekf')")
    t = log["ekf_t_s"]
    state = log["ekf_state"]
    step = np.searchsorted(log["t_s"], t).clip(0, len(log["t_s"]) - 1)
    truth = log["pose"][step]
    position_error = np.linalg.norm(state[:, :2] - truth[:, :2], axis=1)
    heading_error = wrap_angle(state[:, 2] - truth[:, 2])
    car_error = np.array([
        layout.cars.car_pose_w(0, p_est).distance_to(layout.cars.car_pose_w(0, p_true))
        for p_est, p_true in zip(state[:, 3], log["true_p_b_m"], strict=True)])
    on_belt = log["wheel_on_belt"][step].any(axis=1)
    every = max(1, round(NEES_SAMPLE_PERIOD_S / float(np.median(np.diff(t)))))
    nees = log["ekf_nees"][::every]
    low, high = nees_band(len(nees))
    return {
        "rectification": spec.rectification,
        "belt_speed_m_s": spec.belt_speed_m_s,
        "seed": spec.seed,
        "position_rmse_m": _rms(position_error),
        "position_max_error_m": float(position_error.max()),
        "position_rmse_on_belt_m": _rms(position_error[on_belt]) if on_belt.any() else None,
        "heading_rmse_rad": _rms(heading_error),
        "car_position_rmse_m": _rms(car_error),
        "p_b_max_error_m": float(np.abs(state[:, 3] - log["true_p_b_m"]).max()),
        "mean_nees": float(nees.mean()),
        "nees_dof": DOF,
        "nees_samples": len(nees),
        "nees_band_95": [low, high],
        "nees_consistent": bool(low <= nees.mean() <= high),
        "features_per_scan_mean": float(np.mean(log["scan_features_used"])) / 2,
        "duration_s": float(log["t_s"][-1]),
    }


def _rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(values))))


