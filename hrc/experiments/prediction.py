"""``hrc predict evaluate``: human motion predictors on the workstation's task, held out.

Loads recorded walks (the project's ``data/humans`` or any supported file or folder), takes
the human goal locations of the workstation layout, runs :func:`humans.evaluation.evaluate`
and writes ``predict.json`` and ``fig_prediction.png`` (ADE and FDE against the horizon for
each predictor, and the goal-classification accuracy against the fraction of the walk seen).
"""

from __future__ import annotations

from pathlib import Path
from typing import TextIO

import numpy as np

from hrc.errors import UserError
from hrc.io import atomic_write_json
from hrc.layout import Layout, default_layout_path, load_layout
from humans.datasets import default_data_path, load_trajectories
from humans.episodes import Goal
from humans.errors import DataError
from humans.evaluation import EvaluationConfig, evaluate
from humans.library import as_goals
from humans.prediction.base import predictor_names


def layout_goals(layout: Layout) -> tuple[Goal, ...]:
    """The layout's human goal locations as the human models' goals (W, m); at least two,
    else a DataError naming the layout file."""
    goals = as_goals(layout.human_goals)
    if len(goals) < 2:
        raise DataError(f"{layout.source or layout.name}: human_goals: expected at least 2 "
                        f"goal locations, got {len(goals)}")
    return goals


def resolve_predictors(name: str) -> tuple[str, ...]:
    """``all`` or one registered name (a UserError naming --predictor otherwise)."""
    names = predictor_names()
    if name != "all" and name not in names:
        raise UserError(f"--predictor: expected all or one of {', '.join(names)}, got {name!r}")
    return names if name == "all" else (name,)


def run_predict_evaluate(names: tuple[str, ...], config: EvaluationConfig, seed: int,
                         data: Path | None = None, layout_path: Path | None = None,
                         out: Path | None = None, progress: TextIO | None = None) -> dict:
    data = data or default_data_path()
    layout = load_layout(layout_path or default_layout_path())
    goals = layout_goals(layout)
    walks = load_trajectories(data, rate_hz=1.0 / config.step_s)

    def report(message: str) -> None:
        if progress is not None:
            print(f"predict: {message}", file=progress, flush=True)

    report(f"{len(walks)} recorded walks from {data}; goals "
           + ", ".join(g.name for g in goals))
    try:
        metrics = evaluate(walks, goals, names, config, np.random.default_rng(seed), report)
    except DataError as err:
        raise DataError(f"{data}: {err}") from None
    metrics.update(seed=seed, data=str(data), layout=str(layout.source or layout.name))
    if out is not None:
        atomic_write_json(out / "predict.json", metrics)
    return metrics


def render_predict(metrics: dict) -> str:
    """ADE / FDE per predictor and horizon, then the goal accuracy, as text tables."""
    horizons = [f"{h:g}" for h in metrics["horizons_s"]]
    width = max(len(n) for n in metrics["predictors"]) + 2
    head = f"{'ADE / FDE (m)':<{width}}" + "".join(f"{h + ' s':>15}" for h in horizons)
    lines = [head]
    for name, errors in metrics["predictors"].items():
        cells = [_pair(errors["ade_m"][h], errors["fde_m"][h]) for h in horizons]
        lines.append(f"{name:<{width}}" + "".join(f"{c:>15}" for c in cells))
    fractions = metrics["goal_accuracy"]
    lines += ["", f"goal accuracy ({metrics['goal_classifier']}) after a fraction of the walk:",
              "  " + "  ".join(f"{f}: {a:.2f}" for f, a in fractions.items()),
              "", f"test: {metrics['n_test_trajectories']} recorded walks, "
              f"{metrics['n_test_episodes']} episodes, {metrics['n_test_walks']} walks"]
    return "\n".join(lines)


def _pair(ade: float | None, fde: float | None) -> str:
    if ade is None or fde is None:
        return "-"
    return f"{ade:.3f} / {fde:.3f}"
