"""`hrc humans playback` and `hrc predict evaluate`: numbers, outputs, and bad input."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hrc.cli import main
from hrc.experiments.playback import dataset_of, played_walk_speeds, run_playback

ROOT = Path(__file__).resolve().parents[2]


def _hrc(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hrc.cli", *args], capture_output=True,
                          text=True, cwd=ROOT, timeout=600)


@pytest.fixture(scope="module")
def playback(tmp_path_factory):
    return run_playback(trials=12, seed=3, out=tmp_path_factory.mktemp("playback"))


def test_playback_keeps_the_point_to_point_walking_speed(playback):
    citr = playback["metrics"]["datasets"]["citr_p2p"]
    assert citr["recorded_m_s"]["n"] == 110
    assert citr["recorded_m_s"]["mean"] == pytest.approx(1.40, abs=0.01)
    played = citr["playback_m_s"]
    assert 1.2 <= played["mean"] <= 1.5
    assert played["mean"] == pytest.approx(citr["recorded_m_s"]["mean"], rel=0.06)
    assert played["sd"] == pytest.approx(citr["recorded_m_s"]["sd"], rel=0.25)
    assert citr["ks_statistic"] < 0.25


def test_playback_trials_have_eight_motions_and_the_paper_s_task_time(playback):
    metrics = playback["metrics"]
    assert metrics["motions_per_trial"] == 8
    assert all(len(e.walks) == 8 for e in playback["episodes"])
    assert 130.0 < metrics["human_task_time_s"]["mean"] < 190.0      # paper: 160.3 s
    assert metrics["goal_directed_walks"] == 111                      # 3 Vicon walks wander


def test_played_walk_speed_is_path_over_duration():
    from humans.episodes import Episode, Goal, Walk
    from humans.trajectory import Trajectory

    t = np.arange(0.0, 4.01, 0.1)
    x = np.clip(t - 1.0, 0.0, 2.0) * 1.5                     # 3 m in 2 s from t = 1 s
    trace = Trajectory("p", t, np.stack([x, np.zeros_like(x)], axis=1))
    episode = Episode(trace, (Goal("a", 0.0, 0.0), Goal("b", 3.0, 0.0)),
                      (Walk(0, 1, 1.0, 3.0, "x/citr_p2p/f.csv"),))
    progress = np.arange(0.0, 4.0001, 0.05)
    speeds = played_walk_speeds(episode, progress, trace.position_at(progress))
    assert speeds == [("x/citr_p2p/f.csv", pytest.approx(1.5, abs=1e-9))]


def test_dataset_is_the_first_folder_below_the_data_root(tmp_path):
    assert dataset_of(str(tmp_path / "citr_p2p" / "p2p_bi" / "a.csv"), tmp_path) == "citr_p2p"
    assert dataset_of(str(tmp_path / "walks.csv"), tmp_path) == "walks"


def test_playback_cli_writes_json_and_figure(tmp_path, capsys):
    assert main(["humans", "playback", "--trials", "2", "--out", str(tmp_path), "--json"]) == 0
    metrics = json.loads(capsys.readouterr().out)
    assert metrics["trials"] == 2
    assert json.loads((tmp_path / "playback.json").read_text()) == metrics
    assert (tmp_path / "fig_playback.png").stat().st_size > 20_000


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


@pytest.mark.parametrize("command", [["humans", "playback"], ["predict", "evaluate"]])
def test_bad_data_is_one_line_and_exit_code_2(tmp_path, command):
    nan = _write(tmp_path / "nan.csv", "agent_id,t_s,x_m,y_m\na,0,0,0\na,0.1,nan,0\n")
    cases = [(["--data", str(tmp_path / "missing.csv")], "missing.csv"),
             (["--data", str(nan)], "nan.csv: row 3: x_m"),
             (["--layout", str(tmp_path / "none.toml")], "none.toml")]
    for extra, fragment in cases:
        result = _hrc(*command, *extra, "--out", str(tmp_path / "out"))
        assert result.returncode == 2, result.stderr
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and fragment in lines[0], result.stderr
        assert "Traceback" not in result.stderr


@pytest.mark.parametrize("args, fragment", [
    (["predict", "evaluate", "--horizons", "0,2"], "--horizons"),
    (["predict", "evaluate", "--horizons", "1,11"], "--horizons"),
    (["predict", "evaluate", "--horizons", "a"], "--horizons"),
    (["predict", "evaluate", "--predictor", "oracle"], "oracle"),
    (["humans", "playback", "--trials", "0"], "--trials"),
])
def test_bad_options_are_one_line_and_exit_code_2(args, fragment, tmp_path):
    result = _hrc(*args, "--out", str(tmp_path))
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0], result.stderr


def test_predict_evaluate_json_has_the_issue_s_keys(tmp_path, capsys):
    assert main(["predict", "evaluate", "--predictor", "cv", "--horizons", "1,2",
                 "--out", str(tmp_path), "--json"]) == 0
    metrics = json.loads(capsys.readouterr().out)
    assert set(metrics["predictors"]) == {"cv"}
    assert set(metrics["predictors"]["cv"]) >= {"ade_m", "fde_m"}
    assert set(metrics["predictors"]["cv"]["ade_m"]) == {"1", "2"}
    ade = metrics["predictors"]["cv"]["ade_m"]
    assert 0.0 < ade["1"] < ade["2"] < 1.0
    assert set(metrics["goal_accuracy"]) == {f"{f / 10:g}" for f in range(1, 10)}
    assert metrics["n_test_trajectories"] == 22    # goal-directed, of 23 test recordings
    assert json.loads((tmp_path / "predict.json").read_text()) == metrics
    assert (tmp_path / "fig_prediction.png").stat().st_size > 20_000
