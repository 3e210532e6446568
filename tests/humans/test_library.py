"""The motion library: trimming, selection, retargeting, goal sequences and episodes."""

from __future__ import annotations

from itertools import pairwise

import numpy as np
import pytest

from humans.episodes import Goal
from humans.errors import DataError
from humans.library import (
    LibraryConfig,
    MotionLibrary,
    TaskConfig,
    goal_sequence,
    is_goal_directed,
    make_episode,
    retarget,
    trim_standing,
)
from humans.trajectory import Trajectory
from navstack.errors import ConfigError

GOALS = (Goal("rack", 1.9, -3.7), Goal("table", -1.9, -1.9),
         Goal("line-upstream", -1.8, -0.4), Goal("line-downstream", 1.8, -0.4))


def _wobbly(length_m=13.0, speed_m_s=1.4, rate_hz=20.0, wobble_m=0.15, angle_rad=0.3,
            origin=(5.0, -2.0), name="drone") -> Trajectory:
    """A crossing along a rotated chord: speed varying around speed_m_s, lateral sine wobble
    that is zero at both ends."""
    t = np.arange(int(length_m / speed_m_s * rate_hz) + 1) / rate_hz
    u = t / t[-1]
    s = length_m * (u + 0.03 * np.sin(2 * np.pi * u))          # monotone, not uniform
    lateral = wobble_m * np.sin(3 * np.pi * u)
    c, si = np.cos(angle_rad), np.sin(angle_rad)
    xy = np.array(origin) + np.stack([c * s - si * lateral, si * s + c * lateral], axis=1)
    return Trajectory(name, t, xy, f"synthetic/{name}")


def _straight(length_m=4.0, speed_m_s=0.5, rate_hz=10.0) -> Trajectory:
    t = np.arange(int(length_m / speed_m_s * rate_hz) + 1) / rate_hz
    speed = speed_m_s * (1.0 + 0.3 * np.sin(np.linspace(0.0, 6.0, len(t))))
    x = np.r_[0.0, np.cumsum(speed[:-1] / rate_hz)]
    return Trajectory("vicon", t, np.stack([x, np.zeros_like(x)], axis=1), "synthetic/vicon")


def _with_standing(walk: Trajectory, before_s=2.0, after_s=3.0, rate_hz=10.0) -> Trajectory:
    """The walk with standing (1 cm jitter, 0.1 m/s at most) before and after, from t = 5 s."""
    rng = np.random.default_rng(1)
    pre = np.arange(1, int(before_s * rate_hz) + 1) / rate_hz
    post = np.arange(1, int(after_s * rate_hz) + 1) / rate_hz
    jitter = lambda n: rng.uniform(-0.003, 0.003, (n, 2))  # noqa: E731
    t = np.r_[pre - pre[-1] - 1 / rate_hz, walk.t_s, walk.t_s[-1] + post] + 5.0
    xy = np.r_[walk.start_m + jitter(len(pre)), walk.xy_m, walk.end_m + jitter(len(post))]
    return Trajectory(walk.agent_id, t, xy, walk.source)


def _chord_coords(traj: Trajectory, start, end):
    start, end = np.asarray(start, float), np.asarray(end, float)
    e = (end - start) / np.hypot(*(end - start))
    n = np.array([-e[1], e[0]])
    offsets = traj.xy_m - start
    return offsets @ e, offsets @ n


# --- retargeting -------------------------------------------------------------------------

def test_retarget_keep_duration_scales_along_path_and_keeps_wobble_and_times():
    walk = _wobbly()
    start, end = GOALS[1].xy_m, GOALS[3].xy_m                 # table -> line-downstream
    out = retarget(walk, start, end, keep="duration")
    k = np.hypot(*(end - start)) / np.hypot(*(walk.end_m - walk.start_m))
    s, lateral = _chord_coords(walk, walk.start_m, walk.end_m)
    s_new, lateral_new = _chord_coords(out, start, end)
    assert out.t_s == pytest.approx(walk.t_s - walk.t_s[0], abs=0.0)
    assert out.duration_s == walk.duration_s
    assert lateral_new == pytest.approx(lateral, abs=1e-9)
    assert np.abs(lateral).max() > 0.1                        # there is wobble to keep
    assert s_new == pytest.approx(k * s, abs=1e-9)
    assert np.abs(out.start_m - start).max() < 1e-9
    assert np.abs(out.end_m - end).max() < 1e-9


def test_retarget_keep_speed_keeps_every_step_speed():
    walk = _wobbly()
    out = retarget(walk, GOALS[0].xy_m, GOALS[2].xy_m, keep="speed")
    assert out.t_s[0] == 0.0
    assert out.speeds_m_s == pytest.approx(walk.speeds_m_s, abs=1e-9)
    assert np.abs(out.end_m - GOALS[2].xy_m).max() < 1e-9


def test_retarget_keep_speed_scales_a_straight_walks_duration_by_k():
    walk = _straight(length_m=4.0)
    end = np.array([1.0, 2.0])
    out = retarget(walk, (1.0, -1.0), end, keep="speed")        # 3 m
    k = 3.0 / walk.end_m[0]
    assert 0.7 < k < 0.8
    assert out.duration_s == pytest.approx(k * walk.duration_s, abs=1e-9)
    assert out.speeds_m_s == pytest.approx(walk.speeds_m_s, abs=1e-9)
    assert np.abs(out.xy_m[:, 0] - 1.0).max() < 1e-12           # straight along +y
    assert np.diff(out.t_s) == pytest.approx(k * np.diff(walk.t_s), abs=1e-9)


@pytest.mark.parametrize("keep", ["speed", "duration"])
def test_retarget_onto_its_own_chord_is_the_identity(keep):
    walk = _wobbly().shifted(3.0)
    out = retarget(walk, walk.start_m, walk.end_m, keep=keep)
    assert out.xy_m == pytest.approx(walk.xy_m, abs=1e-9)
    assert out.t_s == pytest.approx(walk.t_s - 3.0, abs=1e-9)


def test_retarget_keep_speed_keeps_the_time_of_standing_steps():
    walk = _straight()
    t = np.r_[walk.t_s, walk.t_s[-1] + [0.5, 1.5]]
    standing = Trajectory("p", t, np.r_[walk.xy_m, walk.xy_m[[-1, -1]]], "stands at the end")
    out = retarget(standing, (0.0, 0.0), (2.0, 0.0), keep="speed")
    assert np.diff(out.t_s)[-2:] == pytest.approx([0.5, 1.0], abs=1e-12)
    assert out.speeds_m_s == pytest.approx(standing.speeds_m_s, abs=1e-9)


def test_retarget_rejects_a_walk_without_chord_and_a_bad_keep():
    loop = Trajectory("p", [0.0, 1.0, 2.0], [[0.0, 0.0], [1.0, 0.0], [0.005, 0.0]], "loop")
    with pytest.raises(DataError, match="chord"):
        retarget(loop, (0.0, 0.0), (1.0, 0.0))
    with pytest.raises(DataError, match="keep"):
        retarget(_straight(), (0.0, 0.0), (1.0, 0.0), keep="shape")
    with pytest.raises(DataError, match="target"):
        retarget(_straight(), (1.0, 0.0), (1.0, 0.0))


# --- trimming and selection --------------------------------------------------------------

def test_trim_standing_drops_the_standing_at_both_ends():
    walk = _straight(length_m=4.0, speed_m_s=0.5)
    padded = _with_standing(walk, before_s=2.0, after_s=3.0)
    assert padded.duration_s == pytest.approx(walk.duration_s + 5.0)
    trimmed = trim_standing(padded, speed_m_s=0.2)
    assert trimmed.t_s[0] == 0.0
    assert trimmed.duration_s == pytest.approx(walk.duration_s, abs=1e-9)
    assert trimmed.xy_m == pytest.approx(walk.xy_m, abs=1e-12)
    assert trimmed.speeds_m_s[[0, -1]].min() > 0.2


def test_trim_standing_keeps_a_walk_that_is_walking_at_both_ends():
    walk = _wobbly()
    assert trim_standing(walk).xy_m == pytest.approx(walk.xy_m, abs=0.0)
    still = Trajectory("p", [0.0, 1.0, 2.0], [[0.0, 0.0], [0.1, 0.0], [0.15, 0.0]], "still")
    with pytest.raises(DataError, match=r"never faster than 0\.2 m/s"):
        trim_standing(still)


def _u_turn() -> Trajectory:
    t = np.arange(61) / 10.0
    x = 3.0 * np.sin(np.pi * t / 6.0 * 1.15)                      # out 3 m, back past the start
    return Trajectory("u", t, np.stack([x, 0.2 * np.sin(np.pi * t / 6.0)], axis=1), "u-turn")


def test_is_goal_directed():
    assert is_goal_directed(_wobbly()) and is_goal_directed(_straight())
    u_turn = _u_turn()
    chord = np.hypot(*(u_turn.end_m - u_turn.start_m))
    assert chord > 1.0 and u_turn.path_length_m / chord > 1.6    # far enough, but back again
    assert not is_goal_directed(u_turn)
    back = Trajectory("b", [0.0, 1.0, 2.0], [[0.0, 0.0], [3.0, 0.0], [0.5, 0.0]], "back")
    assert not is_goal_directed(back)                               # chord 0.5 m < 1 m
    zigzag = Trajectory("z", [0.0, 1.0, 2.0, 3.0],
                        [[0.0, 0.0], [1.0, 1.0], [2.0, -1.0], [3.0, 0.0]], "zigzag")
    assert zigzag.path_length_m / 3.0 == pytest.approx(1.688, abs=1e-3)
    assert is_goal_directed(zigzag, max_detour=1.8)
    assert not is_goal_directed(zigzag)


# --- the library -------------------------------------------------------------------------

def _walks() -> list[Trajectory]:
    return [_wobbly(name="d1"), _wobbly(wobble_m=-0.3, angle_rad=2.0, name="d2"),
            _with_standing(_straight())]


def test_library_retargets_every_walk_onto_every_ordered_pair():
    walks = _walks()
    library = MotionLibrary(walks, GOALS)
    assert len(library) == len(walks) * 4 * 3 == 36
    assert library.dropped == () and all(v.kept for v in library.verdicts)
    for i, a in enumerate(GOALS):
        for j, b in enumerate(GOALS):
            if i == j:
                continue
            motions = library.motions(i, j)
            assert len(motions) == 3
            for motion, walk in zip(motions, library.kept, strict=True):
                assert np.abs(motion.start_m - a.xy_m).max() < 1e-9
                assert np.abs(motion.end_m - b.xy_m).max() < 1e-9
                assert motion.speeds_m_s == pytest.approx(walk.speeds_m_s, abs=1e-9)
    assert library.kept[2].t_s[0] == 0.0 and library.kept[2].speeds_m_s[0] > 0.2   # trimmed
    with pytest.raises(DataError, match="no motions"):
        library.motions(1, 1)


def test_library_says_which_walks_it_drops_and_why():
    still = Trajectory("s", [0.0, 1.0], [[0.0, 0.0], [0.1, 0.0]], "still")
    library = MotionLibrary([_u_turn(), _straight(), still], GOALS)
    assert len(library) == 12 and len(library.kept) == 1
    assert [v.index for v in library.dropped] == [0, 2]
    assert "detour" in library.dropped[0].reason and library.dropped[0].source == "u-turn"
    assert "never faster" in library.dropped[1].reason
    with pytest.raises(DataError, match="none of the 1 walks"):
        MotionLibrary([_u_turn()], GOALS)


def test_library_keep_duration_and_sampling_is_deterministic():
    library = MotionLibrary(_walks(), GOALS, LibraryConfig(keep="duration"))
    assert library.motions(0, 1)[0].duration_s == library.kept[0].duration_s
    draws = [library.sample(2, 3, np.random.default_rng(7)) for _ in range(2)]
    assert draws[0] is draws[1]
    counts = {id(m): 0 for m in library.motions(2, 3)}
    rng = np.random.default_rng(0)
    for _ in range(300):
        counts[id(library.sample(2, 3, rng))] += 1
    assert min(counts.values()) > 70                              # uniform over 3 motions


def test_library_accepts_layout_goals_and_rejects_coincident_goals():
    class Place:
        def __init__(self, name, x, y):
            self.name, self.position_w = name, np.array([x, y])

    library = MotionLibrary([_straight()], [Place("a", 0.0, 0.0), Place("b", 2.0, 0.0)])
    assert library.goals == (Goal("a", 0.0, 0.0), Goal("b", 2.0, 0.0))
    with pytest.raises(DataError, match="less than 1 cm apart"):
        MotionLibrary([_straight()], [Goal("a", 0.0, 0.0), Goal("b", 0.0, 0.001)])


# --- the task ----------------------------------------------------------------------------

def test_task_config_validates():
    config = TaskConfig()
    assert (config.motions_per_trial, config.dwell_min_s, config.dwell_max_s) == (8, 8.0, 22.0)
    with pytest.raises(ConfigError, match="dwell_max_s"):
        TaskConfig(dwell_min_s=5.0, dwell_max_s=4.0)
    with pytest.raises(ConfigError, match="task_order"):
        TaskConfig(task_order=(0, 1, 1, 3))
    with pytest.raises(ConfigError, match="follow_order_probability"):
        TaskConfig(follow_order_probability=1.5)
    with pytest.raises(ConfigError, match="task_order"):
        goal_sequence(TaskConfig(task_order=(0, 2, 1)), 4, np.random.default_rng(0))


def test_goal_sequence_follows_the_order_three_times_in_four():
    config = TaskConfig(task_order=(0, 1, 2, 3))
    successor = {0: 1, 1: 2, 2: 3, 3: 0}
    follows = steps = 0
    firsts = np.zeros(4)
    for seed in range(600):
        sequence = goal_sequence(config, 4, np.random.default_rng(seed))
        assert len(sequence) == 9 and set(sequence) <= {0, 1, 2, 3}
        assert all(a != b for a, b in pairwise(sequence))
        follows += sum(successor[a] == b for a, b in pairwise(sequence))
        steps += 8
        firsts[sequence[0]] += 1
    assert follows / steps == pytest.approx(0.75, abs=0.03)
    assert firsts.min() > 600 / 4 * 0.75                          # first goal uniform
    assert goal_sequence(config, 4, np.random.default_rng(0), first_goal=2)[0] == 2
    always = goal_sequence(TaskConfig(follow_order_probability=1.0, task_order=(3, 1, 0, 2)),
                           4, np.random.default_rng(0), first_goal=3)
    assert always == [3, 1, 0, 2, 3, 1, 0, 2, 3]


def _episode(seed: int, config: TaskConfig | None = None):
    config = config or TaskConfig()
    library = MotionLibrary(_walks(), GOALS)
    return make_episode(library, config, np.random.default_rng(seed)), library


def test_make_episode_is_reproducible_from_the_seed():
    a, _ = _episode(3)
    b, _ = _episode(3)
    c, _ = _episode(4)
    assert np.array_equal(a.trajectory.t_s, b.trajectory.t_s)
    assert np.array_equal(a.trajectory.xy_m, b.trajectory.xy_m)
    assert a.walks == b.walks and a.walks != c.walks


@pytest.mark.parametrize("seed", range(5))
def test_make_episode_walks_dwells_and_trace(seed):
    config = TaskConfig()
    episode, library = _episode(seed, config)
    trace, walks = episode.trajectory, episode.walks
    assert len(walks) == 8 and len(episode.goal_sequence) == 9
    assert episode.goals == GOALS
    assert np.diff(trace.t_s) == pytest.approx(0.1, abs=1e-9)      # uniform at rate_hz
    assert trace.t_s[0] == 0.0
    ends = [w.depart_s for w in walks] + [trace.t_s[-1]]
    starts = [0.0] + [w.arrive_s for w in walks]
    dwells = np.subtract(ends, starts)
    assert dwells.min() >= config.dwell_min_s - 1e-9
    assert dwells.max() <= config.dwell_max_s + 1e-9
    for walk in walks:
        arrive = trace.position_at(walk.arrive_s)[0]
        assert np.hypot(*(arrive - GOALS[walk.end_goal].xy_m)) < 1e-3
        before = trace.xy_m[trace.t_s <= walk.depart_s][-1]         # still at the goal
        assert np.hypot(*(before - GOALS[walk.start_goal].xy_m)) < 1e-9
        durations = {m.duration_s for m in library.motions(walk.start_goal, walk.end_goal)}
        assert min(abs(walk.duration_s - d) for d in durations) < 1e-9
    for start, end in zip(starts, ends, strict=True):               # standing while dwelling
        during = trace.xy_m[(trace.t_s >= start - 1e-9) & (trace.t_s <= end + 1e-9)]
        assert np.ptp(during, axis=0).max() < 1e-9
    assert trace.speeds_m_s.max() < 1.4 * 1.3                       # no faster than recorded


def test_make_episode_dwells_are_spread_over_their_range():
    dwells = []
    for seed in range(20):
        episode, _ = _episode(seed)
        dwells += [b.depart_s - a.arrive_s for a, b in pairwise(episode.walks)]
    dwells = np.array(dwells)
    assert dwells.mean() == pytest.approx(15.0, abs=0.8)
    assert dwells.min() < 9.0 and dwells.max() > 21.0
