"""``hrc humans playback``: recorded walks replayed in the workstation, speeds compared.

The motion library retargets every goal-directed recorded walk onto the workstation's human
goals (:mod:`humans.library`); ``trials`` seeded task episodes of 8 motions are played by a
:class:`~hrc.world.playback.PlaybackPerson` stepped at ``dt_s`` (no robot in the way, so she
never pauses). Each played walk's speed is its path length over its duration, measured from
the person's positions; the recorded walks' speeds are the same quantity on the trimmed
recordings. Both distributions are reported per data set (the folder under the data root)
with a two-sample Kolmogorov-Smirnov test, and the human task time per trial.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy import stats

from hrc.experiments.prediction import layout_goals
from hrc.experiments.statistics import mean_sd
from hrc.io import atomic_write_json
from hrc.layout import default_layout_path, load_layout
from hrc.world.playback import PlaybackConfig, PlaybackPerson
from humans.datasets import default_data_path, load_trajectories
from humans.episodes import Episode
from humans.library import MotionLibrary, TaskConfig, make_episode

DT_S = 0.05


def dataset_of(source: str, root: Path) -> str:
    """The data set a file belongs to: its first folder below ``root`` (else its stem)."""
    path = Path(source).resolve()
    try:
        relative = path.relative_to(root.resolve())
    except ValueError:
        return path.stem
    return relative.parts[0] if len(relative.parts) > 1 else path.stem


def play(episode: Episode, config: PlaybackConfig, dt_s: float = DT_S
         ) -> tuple[np.ndarray, np.ndarray, PlaybackPerson]:
    """Step a person through the episode with no robot: (progress times, positions, person)."""
    person = PlaybackPerson(episode, config)
    progress, positions = [person.progress_s], [person.position_w]
    while not person.done:
        person.step(dt_s, None)
        progress.append(person.progress_s)
        positions.append(person.position_w)
    return np.asarray(progress), np.asarray(positions), person


def played_walk_speeds(episode: Episode, progress_s: np.ndarray,
                       positions_w: np.ndarray) -> list[tuple[str, float]]:
    """(source, path length over duration) of every walk of a played episode; the path runs
    from her position at the departure to the one at the arrival (on her progress clock)."""
    out = []
    trace = episode.trajectory
    for walk in episode.walks:
        inside = (progress_s > walk.depart_s + 1e-9) & (progress_s < walk.arrive_s - 1e-9)
        along = np.vstack([trace.position_at(walk.depart_s), positions_w[inside],
                           trace.position_at(walk.arrive_s)])
        length_m = float(np.hypot(*np.diff(along, axis=0).T).sum())
        out.append((walk.source, length_m / walk.duration_s))
    return out


def _summary(speeds: list[float]) -> dict:
    values = np.asarray(speeds, float)
    return {"n": len(values), **mean_sd(values), "p10": float(np.percentile(values, 10)),
            "p50": float(np.percentile(values, 50)), "p90": float(np.percentile(values, 90))}


def run_playback(trials: int, seed: int, data: Path | None = None,
                 layout_path: Path | None = None, out: Path | None = None) -> dict:
    root = data or default_data_path()
    layout = load_layout(layout_path or default_layout_path())
    library = MotionLibrary(load_trajectories(root), layout_goals(layout))
    rng = np.random.default_rng(seed)
    task, config = TaskConfig(), PlaybackConfig()
    episodes = [make_episode(library, task, rng, f"trial-{k}") for k in range(trials)]
    recorded: dict[str, list[float]] = {}
    for walk in library.kept:
        recorded.setdefault(dataset_of(walk.source, root), []).append(walk.mean_speed_m_s)
    played: dict[str, list[float]] = {}
    task_times, paths = [], []
    for episode in episodes:
        progress, positions, person = play(episode, config)
        task_times.append(person.task_time_s)
        paths.append(positions)
        for source, speed in played_walk_speeds(episode, progress, positions):
            played.setdefault(dataset_of(source, root), []).append(speed)
    per_set = {}
    for name, speeds in recorded.items():
        entry = {"recorded_m_s": _summary(speeds)}
        if name in played:
            entry["playback_m_s"] = _summary(played[name])
            test = stats.ks_2samp(speeds, played[name])
            entry["ks_statistic"], entry["ks_p_value"] = float(test.statistic), float(test.pvalue)
        per_set[name] = entry
    metrics = {
        "trials": trials, "seed": seed, "data": str(root),
        "motions_per_trial": task.motions_per_trial,
        "recorded_walks": len(library.verdicts), "goal_directed_walks": len(library.kept),
        "dropped_walks": {v.agent_id: v.reason for v in library.dropped},
        "motions": len(library), "datasets": per_set,
        "walking_speed_playback_m_s": _summary([s for v in played.values() for s in v]),
        "human_task_time_s": _summary(task_times),
        "goals": [g.name for g in library.goals]}
    if out is not None:
        atomic_write_json(out / "playback.json", metrics)
    return {"metrics": metrics, "paths": paths, "episodes": episodes, "layout": layout,
            "recorded": recorded, "played": played}


def render_playback(metrics: dict) -> str:
    lines = [f"{metrics['goal_directed_walks']} of {metrics['recorded_walks']} recorded walks "
             f"are goal-directed: {metrics['motions']} motions; {metrics['trials']} trials of "
             f"{metrics['motions_per_trial']} motions",
             "", f"{'walking speed (m/s)':<24}{'n':>6}{'mean':>8}{'sd':>8}{'p10':>8}{'p50':>8}"
             f"{'p90':>8}   KS p"]
    for name, entry in metrics["datasets"].items():
        for label in ("recorded_m_s", "playback_m_s"):
            if label not in entry:
                continue
            s = entry[label]
            p = f"{entry['ks_p_value']:.3f}" if label == "playback_m_s" else ""
            lines.append(f"{name + ' ' + label.split('_')[0]:<24}{s['n']:>6}{s['mean']:>8.3f}"
                         f"{s['sd']:>8.3f}{s['p10']:>8.3f}{s['p50']:>8.3f}{s['p90']:>8.3f}   {p}")
    t = metrics["human_task_time_s"]
    lines += ["", f"human task time: {t['mean']:.1f} s (sd {t['sd']:.1f}) for "
              f"{metrics['motions_per_trial']} motions; paper 160.3 s (free robot)"]
    return "\n".join(lines)
