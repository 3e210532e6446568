"""`hrc factory` resumes per iteration: a run cut after its first iteration goes on from the
checkpoint, keeps that iteration's row byte for byte and ends as an uninterrupted run does."""

from __future__ import annotations

import io
import pickle
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from hrc.experiments.closed_loop import ClosedLoop, SimulationConfig
from hrc.experiments.factory import CHECKPOINT, FactoryConfig, FactoryRun, FactorySpec, run_factory
from hrc.io import fingerprint
from hrc.world.physics import MovingFloorWorld, WorldConfig
from navstack.config import load_toml
from navstack.geometry import Pose2D
from navstack.robot import ROB_AT_WORK_3
from navstack.surface import Belt, SpeedSchedule, Surface

BATCH = "data/robots/rob_at_work_3_batch.toml"
SPEC = FactorySpec(iterations=2, goal_b_every=2, seed=0)     # the second one goes to Goal-B
WALL_FIELDS = ("wall_s", "real_time_factor")


class InterruptAt(io.StringIO):
    """A progress stream that raises KeyboardInterrupt (Ctrl-C) when a line starting with
    ``prefix`` is printed - after run_factory has saved that iteration's checkpoint and CSV -
    or, with ``copy_to``, copies the checkpoint there instead."""

    def __init__(self, prefix: str, out: Path | None = None, copy_to: Path | None = None):
        super().__init__()
        self.prefix, self.out, self.copy_to = prefix, out, copy_to

    def write(self, text: str) -> int:
        if text.startswith(self.prefix):
            if self.copy_to is None:
                raise KeyboardInterrupt
            self.copy_to.write_bytes((self.out / CHECKPOINT).read_bytes())
        return super().write(text)


def _run_recording_starts(spec: FactorySpec, config: SimulationConfig, out: Path,
                          progress: io.StringIO) -> tuple[dict, list[float]]:
    """run_factory, with the simulated time at which each ClosedLoop.run began."""
    starts: list[float] = []
    original = ClosedLoop.run

    def recording(self, duration_s, commander, stop=None):
        starts.append(self.world.t_s)
        return original(self, duration_s, commander, stop)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(ClosedLoop, "run", recording)
        return run_factory(spec, config, out=out, progress=progress), starts


@pytest.fixture(scope="module")
def config() -> SimulationConfig:
    return load_toml(SimulationConfig, BATCH)


@pytest.fixture(scope="module")
def whole(tmp_path_factory, config):
    """The uninterrupted run; its last checkpoint (after iteration 2) is kept aside."""
    out = tmp_path_factory.mktemp("whole")
    last = out.parent / f"{out.name}_last_checkpoint.pkl"
    result = run_factory(SPEC, config, out=out, progress=InterruptAt("[2/2]", out, last))
    return SimpleNamespace(out=out, result=result, last_checkpoint=last.read_bytes())


@pytest.fixture(scope="module")
def cut(tmp_path_factory, config):
    """The same run, Ctrl-C after its first iteration, then rerun."""
    out = tmp_path_factory.mktemp("cut")
    with pytest.raises(KeyboardInterrupt):
        run_factory(SPEC, config, out=out, progress=InterruptAt("[1/"))
    csv_after_cut = (out / "iterations.csv").read_bytes()
    checkpoint = (out / CHECKPOINT).read_bytes()
    progress = io.StringIO()
    result, starts = _run_recording_starts(SPEC, config, out, progress)
    return SimpleNamespace(out=out, csv_after_cut=csv_after_cut, checkpoint=checkpoint,
                           result=result, starts=starts, progress=progress.getvalue())


def _without_wall(metrics: dict) -> dict:
    return {k: v for k, v in metrics.items() if k not in WALL_FIELDS}


def test_the_cut_run_keeps_its_first_row_byte_for_byte_and_completes(cut):
    lines_after_cut = cut.csv_after_cut.decode().splitlines()
    assert len(lines_after_cut) == 2                     # the header and iteration 1
    assert (cut.out / "iterations.csv").read_bytes().splitlines()[:2] == \
        cut.csv_after_cut.splitlines()
    metrics = cut.result["metrics"]
    assert not cut.result["stored"]
    assert metrics["iterations"] == metrics["completed"] == 2
    assert metrics["goal_b_iterations"] == 1
    assert (cut.out / "factory.json").exists() and not (cut.out / CHECKPOINT).exists()


def test_the_resumed_run_does_not_simulate_the_first_iteration_again(cut):
    """The rerun's one ClosedLoop.run begins where the checkpoint was taken, just after
    iteration 1 returned to Start; its progress says so and reports iteration 2 only."""
    envelope = pickle.loads(cut.checkpoint)
    saved = pickle.loads(envelope["run"])
    first = saved.executive.iterations[0]
    assert envelope["finished"] == 1 and first.outcome == "completed"
    assert cut.starts == [saved.loop.world.t_s]
    assert first.returned_s <= cut.starts[0] < first.returned_s + 0.1     # 25 Hz control
    lines = cut.progress.splitlines()
    assert lines[0] == f"[resume] after iteration 1/2 at sim {cut.starts[0]:.0f} s " \
                       f"(wall {saved.wall_elapsed_s():.0f} s so far)"
    assert [line[:5] for line in lines[1:]] == ["[2/2]"]


def test_a_resumed_run_equals_an_uninterrupted_one(whole, cut):
    """A* planner: rows, CSV, metrics and every logged array are the same, bit for bit, but
    for the wall times."""
    a, b = whole.result, cut.result
    assert a["rows"] == b["rows"]
    assert (whole.out / "iterations.csv").read_bytes() == (cut.out / "iterations.csv").read_bytes()
    assert _without_wall(a["metrics"]) == _without_wall(b["metrics"])
    assert a["arrays"].keys() == b["arrays"].keys()
    differing = [k for k, v in a["arrays"].items()
                 if not np.array_equal(v, b["arrays"][k], equal_nan=v.dtype.kind == "f")]
    assert differing == ["factory_wall_s"]


def test_wall_times_of_a_resumed_run_count_both_sessions(cut):
    saved = pickle.loads(pickle.loads(cut.checkpoint)["run"])
    wall = cut.result["arrays"]["factory_wall_s"]
    metrics = cut.result["metrics"]
    assert np.all(np.diff(wall) >= 0.0) and wall[0] < saved.wall_elapsed_s() < wall[-1]
    assert metrics["wall_s"] == cut.result["run"].wall_elapsed_s() >= wall[-1]
    assert metrics["real_time_factor"] == metrics["simulated_s"] / metrics["wall_s"]


def test_a_checkpoint_after_the_last_iteration_finishes_without_simulating(whole, config,
                                                                           tmp_path):
    (tmp_path / CHECKPOINT).write_bytes(whole.last_checkpoint)
    result, starts = _run_recording_starts(SPEC, config, tmp_path, io.StringIO())
    assert starts == []
    assert result["rows"] == whole.result["rows"]
    assert _without_wall(result["metrics"]) == _without_wall(whole.result["metrics"])


def test_a_checkpoint_of_another_run_is_not_used_and_is_replaced(cut, config, tmp_path):
    """Another seed, another fingerprint: the run starts at t = 0 and its first iteration's
    checkpoint overwrites the other one."""
    (tmp_path / CHECKPOINT).write_bytes(cut.checkpoint)
    other = replace(SPEC, seed=SPEC.seed + 1)
    progress = InterruptAt("[1/")
    with pytest.raises(KeyboardInterrupt):
        _run_recording_starts(other, config, tmp_path, progress)
    lines = progress.getvalue().splitlines()
    assert lines[0].startswith("[resume] ") and "another run's" in lines[0]
    envelope = pickle.loads((tmp_path / CHECKPOINT).read_bytes())
    assert envelope["fingerprint"] == fingerprint(other, config, FactoryConfig())
    assert envelope["fingerprint"] != pickle.loads(cut.checkpoint)["fingerprint"]
    assert envelope["finished"] == 1


def _envelope_with_bad_run(checkpoint: bytes) -> bytes:
    envelope = pickle.loads(checkpoint)
    return pickle.dumps({**envelope, "run": envelope["run"][:1000]})


@pytest.mark.parametrize("damage", [
    lambda ck: b"not a pickle at all",
    lambda ck: ck[: len(ck) // 2],                                      # truncated
    lambda ck: b"",
    lambda ck: pickle.dumps(["a", "list"]),
    _envelope_with_bad_run,                  # the right fingerprint, its run cut short
    lambda ck: pickle.dumps({**pickle.loads(ck), "run": pickle.dumps("not a run")}),
], ids=["garbage", "truncated", "empty", "not-an-envelope", "run-truncated", "not-a-run"])
def test_an_unreadable_checkpoint_is_ignored_and_the_run_starts_over(cut, config, tmp_path,
                                                                     monkeypatch, damage):
    """No traceback: one progress line, then a fresh run (stopped here before simulating)."""
    (tmp_path / CHECKPOINT).write_bytes(damage(cut.checkpoint))
    began = []

    def fresh_only(self, on_iteration=None):
        began.append((self.loop.world.t_s, self.finished_iterations()))
        raise KeyboardInterrupt

    monkeypatch.setattr(FactoryRun, "run", fresh_only)
    progress = io.StringIO()
    with pytest.raises(KeyboardInterrupt):
        run_factory(SPEC, config, out=tmp_path, progress=progress)
    assert began == [(0.0, 0)]
    lines = progress.getvalue().splitlines()
    assert len(lines) == 1 and lines[0].startswith("[resume] ")
    assert "cannot be read" in lines[0] and "starting over" in lines[0]


def test_a_pickled_world_keeps_its_body_in_its_space_and_steps_on_bit_for_bit():
    surface = Surface((Belt(Pose2D(0.0, 0.0, 0.0), 2.0, SpeedSchedule.constant(0.1)),))
    world = MovingFloorWorld(WorldConfig(), ROB_AT_WORK_3, surface, Pose2D(0.3, 0.5, 0.0),
                             np.random.default_rng(0))
    steer, drive = np.full(4, 0.3), np.full(4, 2.0)
    for _ in range(50):
        world.step(steer, drive)
    copy = pickle.loads(pickle.dumps(world))
    assert list(copy.space.bodies) == [copy.body] and copy.body.space is copy.space
    for _ in range(200):
        world.step(steer, drive)
        copy.step(steer, drive)
    assert copy.pose_w == world.pose_w and copy.twist_w == world.twist_w
    assert np.array_equal(copy.wheel_forces_w, world.wheel_forces_w)


def test_a_pickled_ompl_planner_plans():
    from navstack.planning.costmap import Costmap, CostmapConfig
    from navstack.planning.ompl_planner import OmplConfig, OmplPlanner

    costmap = Costmap.covering((-3.0, -3.0), (3.0, 3.0), CostmapConfig(resolution_m=0.05))
    costmap.mark_segments(np.array([[[-3.0, 0.0], [1.5, 0.0]]]))
    costmap.inflate()
    planner = pickle.loads(pickle.dumps(OmplPlanner(OmplConfig())))
    path = planner.plan(costmap, (-2.0, -2.0), (-2.0, 2.0))
    assert np.allclose(path[0], (-2.0, -2.0)) and np.allclose(path[-1], (-2.0, 2.0))
    assert path[:, 0].max() > 1.5                          # round the wall's end
