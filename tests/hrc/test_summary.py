"""The summary job writes each run atomically and resumes from what is stored."""

import io
import json

from hrc.experiments import summary
from hrc.experiments.closed_loop import SimulationConfig
from hrc.experiments.crossing import CrossingSpec
from hrc.experiments.hold import HoldSpec


def _short_plan():
    return [summary.PlannedRun("hold_short", HoldSpec(duration_s=1.0)),
            summary.PlannedRun("crossing_stop", CrossingSpec(belt_stop_at_s=3.0, speed_m_s=0.6))]


def test_runs_are_stored_then_reused_and_recomputed_when_damaged(tmp_path, monkeypatch):
    monkeypatch.setattr(summary, "planned_runs", _short_plan)
    progress = io.StringIO()
    first = summary.run_all(tmp_path, SimulationConfig(), progress)
    assert "stored" not in progress.getvalue()
    stored = json.loads((tmp_path / "runs" / "hold_short.json").read_text())
    assert stored["metrics"] == first["hold_short"]["metrics"]

    progress = io.StringIO()
    second = summary.run_all(tmp_path, SimulationConfig(), progress)
    assert progress.getvalue().count("stored") == 2
    assert second["crossing_stop"]["metrics"] == first["crossing_stop"]["metrics"]

    (tmp_path / "runs" / "hold_short.npz").write_bytes(b"not a zip")
    progress = io.StringIO()
    summary.run_all(tmp_path, SimulationConfig(), progress)
    assert progress.getvalue().count("stored") == 1
    assert not list((tmp_path / "runs").glob(".*.tmp"))


def test_a_belt_that_stops_for_good_is_crossed_on_path(tmp_path, monkeypatch):
    monkeypatch.setattr(summary, "planned_runs", _short_plan)
    results = summary.run_all(tmp_path, SimulationConfig(), None)
    m = results["crossing_stop"]["metrics"]
    assert m["crossed"] and m["max_deviation_m"] < 0.01
