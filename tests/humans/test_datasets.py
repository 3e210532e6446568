"""Loading recorded walks: the real data's numbers, and one test per malformed case."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from humans import datasets
from humans.datasets import (
    default_data_path,
    load_citr_csv,
    load_plain_csv,
    load_trajectories,
    load_vicon_bag,
    load_vicon_csv,
)
from humans.errors import DataError
from humans.trajectory import Trajectory

DATA = default_data_path()
CITR = DATA / "citr_p2p"
VICON = DATA / "crazyflie_human_vicon"
PLAIN_HEADER = "agent_id,t_s,x_m,y_m\n"


@pytest.fixture(scope="module")
def citr() -> list[Trajectory]:
    return load_trajectories(CITR, rate_hz=None)


@pytest.fixture(scope="module")
def everything() -> list[Trajectory]:
    return load_trajectories(DATA)


def _write(tmp_path: Path, text: str, name: str = "walks.csv") -> Path:
    path = tmp_path / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def _plain(rows: list[tuple[str, float, float, float]]) -> str:
    return PLAIN_HEADER + "".join(f"{a},{t},{x},{y}\n" for a, t, x, y in rows)


def _walk(agent: str, n: int = 6, dt_s: float = 0.1, speed_m_s: float = 1.0):
    return [(agent, k * dt_s, k * dt_s * speed_m_s, 0.5) for k in range(n)]


def _error(call, *args, **kwargs) -> str:
    with pytest.raises(DataError) as info:
        call(*args, **kwargs)
    message = str(info.value)
    assert "\n" not in message
    return message


# ----------------------------------------------------------------------------- real data


def test_citr_folder_has_110_crossings_at_1_40_m_s(citr):
    assert len(citr) == 110
    assert sum(len(t) for t in citr) == 29957
    speeds = np.array([t.mean_speed_m_s for t in citr])
    durations = np.array([t.duration_s for t in citr])
    assert speeds.mean() == pytest.approx(1.40, abs=0.02)
    assert durations.min() == pytest.approx(5.1, abs=0.05)
    assert durations.max() == pytest.approx(12.7, abs=0.05)
    assert all(t.t_s[0] == 0.0 for t in citr)
    assert np.diff(citr[0].t_s) == pytest.approx(1 / 29.97)


def test_citr_file_ids_and_source():
    path = CITR / "p2p_uni" / "unidirection_no_vehicle_01_traj_ped_filtered.csv"
    walks = load_citr_csv(path)
    assert len(walks) == 8
    assert walks[0].agent_id == "1" and walks[0].source == str(path)


def test_vicon_bag_and_derived_csv_agree_within_1_mm():
    for bag in sorted(VICON.glob("*.bag")):
        (from_bag,) = load_vicon_bag(bag)
        (from_csv,) = load_vicon_csv(VICON / "derived_csv" / f"{bag.stem}_vicon_hat.csv")
        a, b = from_bag.resampled(10.0), from_csv.resampled(10.0)
        assert len(a) == len(b)
        assert np.abs(a.xy_m - b.xy_m).max() < 1e-3
        assert from_bag.agent_id == bag.stem


def test_vicon_bursts_under_5_ms_are_dropped():
    path = VICON / "derived_csv" / "sylvia_right_angle_vicon_hat.csv"
    (walk,) = load_vicon_csv(path)
    assert len(walk) == 212 - 22
    assert np.diff(walk.t_s).min() >= datasets.VICON_BURST_S


def test_whole_data_folder_loads_each_walk_once(everything):
    assert len(everything) == 114
    vicon = [t for t in everything if "crazyflie" in t.source]
    assert [t.agent_id for t in vicon] == ["sylvia_diagonal", "sylvia_on_phone",
                                           "sylvia_right_angle", "sylvia_turn_around"]
    assert all(t.source.endswith(".bag") for t in vicon)
    assert [t.source for t in everything] == sorted(t.source for t in everything)
    speed = np.mean([t.mean_speed_m_s for t in vicon])
    assert speed == pytest.approx(0.37, abs=0.02)


def test_derived_csv_folder_alone_loads_the_csvs():
    walks = load_trajectories(VICON / "derived_csv")
    assert len(walks) == 4 and all(t.source.endswith("_vicon_hat.csv") for t in walks)


def test_resampling_gives_exactly_the_requested_rate(everything):
    assert all(np.allclose(np.diff(t.t_s), 0.1, rtol=0, atol=1e-9) for t in everything)
    path = CITR / "p2p_bi" / "bidirection_no_vehicle_5v5_01_traj_ped_filtered.csv"
    for rate_hz in (4.0, 25.0):
        walks = load_trajectories(path, rate_hz=rate_hz)
        assert all(np.allclose(np.diff(t.t_s), 1 / rate_hz, rtol=0, atol=1e-9) for t in walks)


def test_default_data_path_names_a_missing_folder(tmp_path, monkeypatch):
    monkeypatch.setattr(datasets, "__file__", str(tmp_path / "humans" / "datasets.py"))
    message = _error(default_data_path)
    assert str(tmp_path / "data" / "humans") in message


# ----------------------------------------------------------------------------- plain CSV


def test_plain_csv_with_two_interleaved_agents_round_trips(tmp_path):
    a, b = _walk("anna", 5), [("bob", 0.05 + k * 0.2, 3.0, -k * 0.1) for k in range(4)]
    rows = sorted(a + b, key=lambda r: r[1])
    path = _write(tmp_path, "x_m,agent_id,y_m,t_s\n"
                  + "".join(f"{x},{n},{y},{t}\n" for n, t, x, y in rows))
    walks = load_trajectories(path, rate_hz=None)
    assert [w.agent_id for w in walks] == ["anna", "bob"]
    for walk, expected in zip(walks, (a, b), strict=True):
        t = np.array([r[1] for r in expected])
        assert walk.t_s == pytest.approx(t - t[0])
        assert walk.xy_m == pytest.approx(np.array([(r[2], r[3]) for r in expected]))
    assert load_plain_csv(path)[1].xy_m.tolist() == walks[1].xy_m.tolist()


def test_plain_csv_drops_a_repeated_row(tmp_path):
    rows = _walk("a")
    path = _write(tmp_path, _plain([*rows[:3], rows[2], *rows[3:]]))
    assert len(load_plain_csv(path)[0]) == len(rows)


# ----------------------------------------------------------------------------- malformed


def test_missing_file(tmp_path):
    path = tmp_path / "nowhere.csv"
    assert _error(load_trajectories, path) == f"{path}: file not found"
    assert str(tmp_path / "no.bag") in _error(load_vicon_bag, tmp_path / "no.bag")


def test_not_a_supported_format(tmp_path):
    path = _write(tmp_path, "a,b,c\n1,2,3\n")
    message = _error(load_trajectories, path)
    assert str(path) in message and "not a supported format" in message
    assert "agent_id,t_s,x_m,y_m" in message
    bag = _write(tmp_path, "not a bag", "fake.bag")
    assert f"{bag}: not a supported format" in _error(load_trajectories, bag)


def test_folder_without_trajectories(tmp_path):
    _write(tmp_path, "# notes\n", "README.md")
    _write(tmp_path, "a,b\n1,2\n", "other.csv")
    message = _error(load_trajectories, tmp_path)
    assert str(tmp_path) in message and "no trajectory files" in message


def test_folder_skips_files_of_no_known_format(tmp_path):
    _write(tmp_path, "a,b\n1,2\n", "other.csv")
    _write(tmp_path, "45.7\n", "ratio.txt")
    _write(tmp_path, _plain(_walk("a")), "sub/walks.csv")
    assert [t.agent_id for t in load_trajectories(tmp_path)] == ["a"]


def test_missing_columns_are_named(tmp_path):
    path = _write(tmp_path, "id,frame,label,x_est\n1,1,ped,0.5\n")
    message = _error(load_trajectories, path)
    assert message.startswith(f"{path}: row 1 (header): missing column y_est")
    message = _error(load_citr_csv, _write(tmp_path, "stamp_s,x_m,y_m\n1,0,0\n", "v.csv"))
    assert "missing columns id, frame, x_est, y_est" in message


def test_unknown_column_in_plain_csv(tmp_path):
    path = _write(tmp_path, "agent_id,t_s,x_m,y_m,speed\na,0,0,0,1\n")
    message = _error(load_trajectories, path)
    assert message.startswith(f"{path}: row 1 (header): speed: unknown column")


def test_empty_file(tmp_path):
    path = _write(tmp_path, "")
    assert _error(load_trajectories, path).startswith(f"{path}: empty file")
    path = _write(tmp_path, PLAIN_HEADER, "header_only.csv")
    assert _error(load_trajectories, path) == (
        f"{path}: empty file: no data rows after the header (line 1)")


def test_value_that_is_not_a_number(tmp_path):
    rows = _plain(_walk("a")).splitlines()
    rows[3] = "a,0.2,zero,0.5"
    path = _write(tmp_path, "\n".join(rows) + "\n")
    assert _error(load_trajectories, path) == (
        f"{path}: row 4: x_m: expected a number, got 'zero'")


def test_empty_field(tmp_path):
    path = _write(tmp_path, PLAIN_HEADER + "a,0,0,0\na,0.1,,0\n")
    assert _error(load_trajectories, path) == (
        f"{path}: row 3: x_m: expected a number, got an empty field")


@pytest.mark.parametrize("bad", ["nan", "inf", "-inf"])
def test_nan_or_inf(tmp_path, bad):
    rows = _plain(_walk("a")).splitlines()
    rows[5] = f"a,0.4,0.4,{bad}"
    path = _write(tmp_path, "\n".join(rows) + "\n")
    message = _error(load_trajectories, path)
    assert message == f"{path}: row 6: y_m: expected a finite number (no NaN or inf), got '{bad}'"


def test_row_with_too_many_fields(tmp_path):
    path = _write(tmp_path, PLAIN_HEADER + "a,0,0,0\na,0.1,0,0,7\n")
    assert _error(load_trajectories, path) == (
        f"{path}: row 3: expected 4 fields as in the header, got 5")


def test_time_not_increasing_within_an_agent(tmp_path):
    rows = _walk("a") + _walk("b")
    rows[4] = ("a", 0.15, 0.4, 0.5)
    path = _write(tmp_path, _plain(rows))
    assert _error(load_trajectories, path) == (
        f"{path}: row 6 (agent a): t_s: expected time increasing within an agent, "
        "got 0.15 after 0.3 (row 5)")


def test_citr_repeated_frame(tmp_path):
    text = "id,frame,label,x_est,y_est,vx_est,vy_est\n" + "".join(
        f"7,{f},ped,{f * 0.04},1.0,1.2,0\n" for f in (100, 101, 102, 102, 103))
    path = _write(tmp_path, text)
    message = _error(load_citr_csv, path)
    assert message.startswith(f"{path}: row 5 (agent 7): frame: expected time increasing")


def test_vicon_time_running_back_is_an_error(tmp_path):
    header = "stamp_s,t_s,x_m,y_m,z_m,qx,qy,qz,qw\n"
    stamps = [100.0, 100.06, 100.0601, 100.12, 100.1, 100.2]
    text = header + "".join(f"{s},{s - 100},{k * 0.03},0,1.6,0,0,0,1\n"
                            for k, s in enumerate(stamps))
    path = _write(tmp_path, text, "walk_vicon_hat.csv")
    message = _error(load_trajectories, path)
    assert message.startswith(f"{path}: row 6 (agent walk_vicon_hat): stamp_s: expected time "
                              "increasing within an agent, got 100.1 after 100.12 (row 5)")
    (walk,) = load_vicon_csv(_write(tmp_path, header + "".join(text.splitlines(True)[1:5]),
                                    "ok_vicon_hat.csv"))
    assert walk.t_s.tolist() == pytest.approx([0.0, 0.06, 0.12])


def test_duplicate_time_with_a_different_position(tmp_path):
    rows = _walk("a")
    rows.insert(3, ("a", rows[2][1], 9.0, 9.0))
    path = _write(tmp_path, _plain(rows))
    assert _error(load_plain_csv, path) == (
        f"{path}: row 5 (agent a): t_s: duplicate time 0.2 with a different position than "
        "row 4, expected one position per time")


def test_gap_splits_a_track(tmp_path):
    rows = _walk("a", 5) + [("a", 3.0 + k * 0.1, 2.0 + k * 0.1, 0.5) for k in range(5)]
    rows += [("a", 9.0 + k * 0.1, 5.0 + k * 0.1, 0.5) for k in range(5)]
    path = _write(tmp_path, _plain(rows))
    walks = load_trajectories(path, rate_hz=None, max_gap_s=1.0)
    assert [w.agent_id for w in walks] == ["a", "a#2", "a#3"]
    assert all(w.t_s[0] == 0.0 and len(w) == 5 for w in walks)
    assert walks[1].start_m.tolist() == [2.0, 0.5]
    assert len(load_trajectories(path, rate_hz=None, max_gap_s=10.0)) == 1


def test_wrong_units_are_rejected(tmp_path):
    path = _write(tmp_path, _plain(_walk("a") + _walk("mm", speed_m_s=1000.0)))
    message = _error(load_trajectories, path)
    assert message.startswith(f"{path}: agent mm (fastest): x_m, y_m: expected metres and "
                              "seconds: 99th-percentile speed ")
    assert message.endswith(" m/s, a walking person stays below 3 m/s")


def test_sample_interval_too_long(tmp_path):
    rows = [("a", k * 2.0, k * 2.0, 0.0) for k in range(5)]
    path = _write(tmp_path, _plain(rows))
    assert _error(load_trajectories, path, max_gap_s=10.0) == (
        f"{path}: agent a: t_s: expected a median sample interval of at most 1 s "
        "(a recorded walk, not waypoints), got 2 s")


def test_too_short_trajectory_dropped_if_others_remain(tmp_path):
    rows = [*_walk("a"), ("b", 0.0, 1.0, 1.0), ("c", 0.0, 2.0, 2.0), ("c", 0.05, 2.05, 2.0)]
    path = _write(tmp_path, _plain(rows))
    assert [w.agent_id for w in load_trajectories(path, rate_hz=None)] == ["a", "c"]
    assert [w.agent_id for w in load_trajectories(path, rate_hz=10.0)] == ["a"]


def test_too_short_trajectory_alone_is_an_error(tmp_path):
    path = _write(tmp_path, _plain([("b", 0.0, 1.0, 1.0)]))
    message = _error(load_trajectories, path)
    assert message.startswith(f"{path}: agent b: t_s: expected at least 2 samples")
    assert "no other trajectory" in message


def test_bag_without_the_topic(tmp_path):
    bag = VICON / "sylvia_diagonal.bag"
    message = _error(load_vicon_bag, bag, topic="/vicon/nobody/nobody")
    assert message.startswith(f"{bag}: topic /vicon/nobody/nobody: not in the bag")
    assert "/vicon/hat/hat" in message


def test_bad_arguments():
    assert "rate_hz" in _error(load_trajectories, CITR, rate_hz=0.0)
    assert "max_gap_s" in _error(load_trajectories, CITR, max_gap_s=-1.0)
