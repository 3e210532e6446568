"""Experiment: sense the line while driving on and off the belt as it stops and restarts.

The belt runs along +x_W over 0 <= y_W <= width at 78.9 mm/s, stops at ``belt_stop_at_s``
and restarts at ``belt_restart_at_s`` with the off-to-on ramp. The robot (heading 0, with
Algorithm 1 fed by its *sensed* floor) drives ``round_trips`` times from the static floor
(y = -1 m) onto the belt (y = +1 m) and back, resting ``dwell_s`` at each end. The belt map
it starts from is off by ``map_error_m`` across the belt; its cameras correct it.

A static/dynamic transition is one passage of the footprint over a belt edge (from the first
corner crossing to the last); each should bring at least one belt-line update (paper: median
1.5 per transition, at least one in every trial).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hrc.experiments.closed_loop import RunSpec, SimulationConfig, simulate
from hrc.experiments.robots import points_in_world
from navstack.geometry import Pose2D
from navstack.surface import Belt, SpeedSchedule, Surface
from navstack.tracking import WaypointPath

RUNNING_THRESHOLD_M_S = 0.010     # the paper's detection point of the off-to-on ramp
STEADY_AFTER_CHANGE_S = 1.0
CLEAR_OF_EDGE_M = 0.15            # optic-flow frames this far from any edge are scored


@dataclass(frozen=True)
class SensingSpec(RunSpec):
    belt_speed_m_s: float = 0.0789
    speed_m_s: float = 0.3
    round_trips: int = 3
    dwell_s: float = 3.0
    belt_stop_at_s: float = 25.0
    belt_restart_at_s: float = 35.0
    belt_start_ramp_s: float = 3.0
    off_belt_y_m: float = -1.0
    on_belt_y_m: float = 1.0


def sensing_setup(spec: SensingSpec) -> tuple[Surface, WaypointPath]:
    schedule = SpeedSchedule.stop_and_restart(spec.belt_speed_m_s, spec.belt_stop_at_s,
                                              spec.belt_restart_at_s,
                                              start_ramp_s=spec.belt_start_ramp_s)
    surface = Surface((Belt(Pose2D(0.0, 0.0, 0.0), spec.belt_width_m, schedule),))
    legs = [(0.0, spec.on_belt_y_m), (0.0, spec.off_belt_y_m)] * spec.round_trips
    path = WaypointPath(Pose2D(0.0, spec.off_belt_y_m, 0.0), tuple(legs), spec.speed_m_s,
                        dwell_s=spec.dwell_s, t_start_s=1.0)
    return surface, path


def run_sensing(spec: SensingSpec, config: SimulationConfig | None = None) -> dict:
    """Run the sensing drive; return metrics (JSON-ready) and the log (for figures)."""
    config = config or SimulationConfig()
    surface, path = sensing_setup(spec)
    log = simulate(path, surface, path.start_w, path.duration_s + spec.dwell_s, config, spec)
    stale_after_s = config.perception.speed.stale_after_s
    metrics = sensing_metrics(log, surface, path, spec, config, stale_after_s)
    return {"metrics": metrics, "log": log, "path": path, "surface": surface}


def true_edges_y_m(belt: Belt) -> np.ndarray:
    """The true alpha_b and beta_b as offsets along y_B of the true belt frame."""
    return np.array([0.0, belt.width_m])


def estimated_edges_in_truth_frame(log: dict, spec: SensingSpec) -> np.ndarray:
    """Estimated edge offsets (N, 2) re-expressed in the true belt frame (map error added)."""
    return log["edge_offset_m"] + spec.map_error_m


def straddle_windows(t_s: np.ndarray, footprint_on: np.ndarray) -> list[tuple[float, float]]:
    """Time spans in which the footprint is partly on and partly off the belt."""
    corners_on = footprint_on.sum(axis=1)
    straddling = (corners_on > 0) & (corners_on < footprint_on.shape[1])
    edges = np.flatnonzero(np.diff(np.concatenate(([0], straddling.astype(int), [0]))))
    return [(float(t_s[a]), float(t_s[b - 1])) for a, b in zip(edges[::2], edges[1::2],
                                                                 strict=True)]


def _first_time(t_s: np.ndarray, condition: np.ndarray, after_s: float) -> float | None:
    hits = np.flatnonzero(condition & (t_s >= after_s))
    return float(t_s[hits[0]]) if len(hits) else None


def _delay(t_event: float | None, t_detected: float | None) -> float | None:
    return None if t_event is None or t_detected is None else t_detected - t_event


def speed_metrics(log: dict, schedule: SpeedSchedule, spec: SensingSpec,
                  stale_after_s: float) -> dict:
    t = log["sense_t_s"]
    truth = np.array([schedule.speed_at(x) for x in t])
    error = log["speed_estimate_m_s"] - truth
    last_change_end = np.zeros_like(t)
    for change in schedule.changes:
        last_change_end = np.where(t >= change.t_s, change.t_s + change.ramp_s, last_change_end)
    steady = (np.abs(truth - spec.belt_speed_m_s) < 1e-12) & (t - last_change_end
                                                               >= STEADY_AFTER_CHANGE_S)
    running = log["speed_running"]
    slow = np.abs(truth) < RUNNING_THRESHOLD_M_S
    t_stopped = _first_time(t, slow, spec.belt_stop_at_s)
    t_started = _first_time(t, ~slow, spec.belt_restart_at_s)
    stale = (t - log["newest_delivered_stamp_s"]) > stale_after_s
    informed = np.isfinite(log["newest_delivered_stamp_s"])
    return {
        "speed_rms_error_mm_s": float(1000 * np.sqrt(np.mean(error[steady] ** 2))),
        "speed_max_error_mm_s": float(1000 * np.max(np.abs(error[informed]))),
        "stop_detection_delay_s": _delay(t_stopped, _first_time(t, ~running, t_stopped or 0)),
        "start_detection_delay_s": _delay(t_started, _first_time(t, running, t_started or 0)),
        "stale_fresh_reports": int(np.sum(log["speed_fresh"] & stale)),
        "stale_ticks": int(np.sum(stale)),
    }


def line_updates_per_transition(log: dict, belt: Belt, footprint_r: np.ndarray
                                ) -> tuple[list[tuple[float, float]], list[int]]:
    """The transitions (time spans) and the belt-line updates within each."""
    corners = points_in_world(log["pose"], footprint_r)
    windows = straddle_windows(log["t_s"], belt.contains(corners))
    updates_t = log.get("edge_update_t_s", np.zeros(0))
    return windows, [int(np.sum((updates_t >= a) & (updates_t <= b))) for a, b in windows]


def edge_metrics(log: dict, surface: Surface, geometry_footprint: np.ndarray,
                 spec: SensingSpec) -> dict:
    belt = surface.belts[0]
    windows, counts = line_updates_per_transition(log, belt, geometry_footprint)
    estimated = estimated_edges_in_truth_frame(log, spec)
    truth = true_edges_y_m(belt)
    errors, crossed_edges = [], set()
    for (_, end), count in zip(windows, counts, strict=True):
        centre_y = belt.to_belt_frame(log["pose"][np.searchsorted(log["t_s"], end), :2])[1]
        crossed = int(np.argmin(np.abs(truth - centre_y)))
        tick = min(np.searchsorted(log["sense_t_s"], end), len(log["sense_t_s"]) - 1)
        if count:
            errors.append(abs(float(estimated[tick, crossed] - truth[crossed])))
            crossed_edges.add(crossed)
    seen = sorted(crossed_edges)
    return {
        "transitions": len(windows),
        "transitions_without_line_update": int(sum(c == 0 for c in counts)),
        "line_updates_per_transition": counts,
        "line_updates_per_transition_median": float(np.median(counts)) if counts else None,
        "line_location_error_after_update_m": max(errors) if errors else None,
        "edges_crossed": [("alpha", "beta")[i] for i in seen],
        "line_location_error_initial_m": float(np.max(np.abs(estimated[0] - truth))),
        "line_location_error_final_m": float(np.max(np.abs(estimated[-1, seen] - truth[seen])))
        if seen else None,
    }


def flow_metrics(log: dict, surface: Surface) -> dict:
    """Optic flow scored on frames clear of any edge: the moving/static decision, and the
    speed error over the running belt, overall and while the robot stands still (when the
    image motion is only the belt's, well inside the phase-correlation range)."""
    if "flow_t_s" not in log:
        return {"flow_frames_scored": 0}
    belt = surface.belts[0]
    y_b = belt.to_belt_frame(log["flow_camera_xy_w"])[:, 1]
    clear = np.minimum(np.abs(y_b), np.abs(y_b - belt.width_m)) >= CLEAR_OF_EDGE_M
    true_velocity = np.array([surface.velocity_at(p, t) for p, t in
                              zip(log["flow_camera_xy_w"], log["flow_t_s"], strict=True)])
    truly_moving = np.linalg.norm(true_velocity, axis=1) > 0.03
    known = log["flow_moving"] >= 0
    scored = clear & known
    error = np.linalg.norm(log["flow_velocity_w"] - true_velocity, axis=1)
    on_moving_belt = scored & truly_moving
    frame_step = np.searchsorted(log["t_s"], log["flow_t_s"]).clip(1, len(log["t_s"]) - 1)
    robot_speed = np.linalg.norm(log["pose"][frame_step, :2] - log["pose"][frame_step - 1, :2],
                                 axis=1) / np.diff(log["t_s"][:2])[0]
    still = on_moving_belt & (robot_speed < 0.01)
    return {
        "flow_frames_scored": int(scored.sum()),
        "flow_unknown_fraction": float(np.mean(~known[clear])) if clear.any() else None,
        "flow_moving_decision_accuracy": float(np.mean(
            (log["flow_moving"][scored] == 1) == truly_moving[scored])) if scored.any() else None,
        "flow_speed_rms_error_mm_s": float(1000 * np.sqrt(np.mean(error[on_moving_belt] ** 2)))
        if on_moving_belt.any() else None,
        "flow_speed_rms_error_robot_still_mm_s": float(1000 * np.sqrt(np.mean(error[still] ** 2)))
        if still.any() else None,
    }


def sensing_metrics(log: dict, surface: Surface, path: WaypointPath, spec: SensingSpec,
                    config: SimulationConfig, stale_after_s: float) -> dict:
    references = np.array([path.sample(t)[0].position for t in log["t_s"]])
    tracking_error = np.linalg.norm(log["pose"][:, :2] - references, axis=1)
    return {
        "belt_speed_m_s": spec.belt_speed_m_s,
        "map_error_m": spec.map_error_m,
        "packet_loss": spec.packet_loss,
        "outage_s": spec.outage_s,
        "seed": spec.seed,
        **speed_metrics(log, surface.belts[0].speed, spec, stale_after_s),
        **edge_metrics(log, surface, config.geometry.footprint_r, spec),
        **flow_metrics(log, surface),
        "max_tracking_error_m": float(tracking_error.max()),
        "duration_s": float(log["t_s"][-1]),
    }
