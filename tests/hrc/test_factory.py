"""The factory evaluation, short: one Goal-B iteration with belt stops and the worker."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from hrc.cli import main
from hrc.experiments.closed_loop import SimulationConfig
from hrc.experiments.factory import (
    CSV_COLUMNS,
    FactoryConfig,
    FactoryRun,
    FactorySpec,
    factory_metrics,
    factory_schedule,
    iteration_rows,
    run_factory,
)
from navstack.config import load_toml

STOPS = ((3.0, 4.0), (20.0, 8.0))        # one during the approach, one during the task


@pytest.fixture(scope="module")
def goal_b_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("factory")
    spec = FactorySpec(iterations=1, goal_b_every=1, scripted_stops=STOPS)
    return out, spec, run_factory(spec, out=out)


def test_the_iteration_completes_through_belt_stops_without_collision(goal_b_run):
    _, _, result = goal_b_run
    metrics = result["metrics"]
    assert metrics["completed"] == 1 and metrics["goal_b_iterations"] == 1
    assert metrics["collisions"] == 0
    assert metrics["belt_stops_during_approach"] >= 1
    assert metrics["belt_stops_during_task"] >= 1
    assert metrics["transitions"] >= 2 and metrics["transitions_without_line_update"] == 0


def test_station_keeping_beside_the_moving_car_is_within_2_cm(goal_b_run):
    _, _, result = goal_b_run
    assert result["metrics"]["station_keeping_mean_deviation_m"] < 0.02


def test_times_are_plausible_against_the_paper(goal_b_run):
    _, _, result = goal_b_run
    row = result["rows"][0]
    task = FactoryConfig().executive
    assert row["task_time_s"] > task.task_duration_s + task.task_b_duration_s
    assert 5.0 < row["navigation_time_s"] < 80.0


def test_outputs_are_written_and_a_rerun_loads_them(goal_b_run):
    out, spec, _ = goal_b_run
    with open(out / "iterations.csv") as handle:
        rows = list(csv.DictReader(handle))
    assert tuple(rows[0]) == CSV_COLUMNS and rows[0]["outcome"] == "completed"
    stored = json.loads((out / "factory.json").read_text())
    assert stored["metrics"]["completed"] == 1
    again = run_factory(spec, out=out)
    assert again["stored"] and again["metrics"] == stored["metrics"]


def test_random_belt_schedule_speeds_and_stops():
    config = FactoryConfig(stops_per_hour=30.0)
    schedule = factory_schedule(config, FactorySpec(), 3600.0, np.random.default_rng(3))
    t = np.arange(0.0, 3600.0, 1.0)
    speed = np.array([schedule.speed_at(x) for x in t])
    running = speed[speed > 0.05]
    assert running.mean() == pytest.approx(0.0789, abs=0.001)
    assert 0.0005 < running.std() < 0.004
    stops = [c for c in schedule.changes if c.speed_m_s == 0.0]
    assert 15 <= len(stops) <= 50


def test_overlapping_scripted_stops_are_one_clear_error(capsys):
    code = main(["factory", "--belt-stop", "10:5", "--belt-stop", "12:5", "--out", "/tmp/x"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "--belt-stop 12:5" in err and "19 s" in err


def test_a_bad_factory_config_is_one_clear_error(tmp_path, capsys):
    bad = tmp_path / "factory.toml"
    bad.write_text("[executive]\ntask_duration_s = -3.0\n")
    code = main(["factory", "--factory-config", str(bad), "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "task_duration_s" in err


def test_a_run_cut_by_its_horizon_aborts_its_unfinished_iteration_with_a_reason():
    """Two iterations asked, a 30 s horizon: the first (it takes ~54 s) is aborted with the
    horizon as its reason, never left 'running'; the second is reported as not begun."""
    config = load_toml(SimulationConfig, "data/robots/rob_at_work_3_batch.toml")
    run = FactoryRun(FactorySpec(iterations=2, goal_b_every=0, worker=False), config,
                     FactoryConfig())
    run.horizon_s = 30.0
    run.run()
    rows = iteration_rows(run)
    assert [r["outcome"] for r in rows] == ["aborted: the run's horizon of 30 s was reached"]
    metrics = factory_metrics(run, run.arrays(), rows, wall_s=1.0)
    assert (metrics["iterations_asked"], metrics["iterations"], metrics["not_begun"]) == (2, 1, 1)
    assert "horizon" in metrics["not_begun_reason"]
    assert metrics["left_station"] == 0 and metrics["completed"] == 0


def test_liveness_figures_of_the_goal_b_run(goal_b_run):
    metrics = goal_b_run[2]["metrics"]
    assert metrics["iterations_asked"] == metrics["iterations"] == 1
    assert metrics["left_station"] == 0
    assert metrics["max_downstream_x_w_m"] < metrics["downstream_limit_x_b_m"] == 7.5
    assert 0.0 <= metrics["max_belt_hold_s"] <= FactoryConfig().executive.max_belt_hold_s


def test_the_seed_where_robot_and_worker_waited_for_each_other_on_the_belt_resolves():
    """Seed 2, Goal-B every third iteration (batch profile): before the bounded holds the robot
    waited behind the car for the worker, who waited for it, and both rode the belt 35 m
    down the line, the iteration left 'running'. Now every iteration ends, the robot stays in
    the station and no hold rides the belt longer than max_belt_hold_s."""
    config = load_toml(SimulationConfig, "data/robots/rob_at_work_3_batch.toml")
    metrics = run_factory(FactorySpec(iterations=6, goal_b_every=3, seed=2), config)["metrics"]
    assert metrics["iterations"] == metrics["iterations_asked"] == 6
    assert all(o.startswith(("skipped: ", "aborted: ")) for o in metrics["skipped_or_aborted"])
    assert metrics["completed"] >= 5 and metrics["collisions"] == 0
    assert metrics["left_station"] == 0 and metrics["max_downstream_x_w_m"] < 7.5
    assert metrics["max_belt_hold_s"] <= FactoryConfig().executive.max_belt_hold_s + 1e-6
    assert metrics["blocked_events"] >= 1          # she did stand in its way
