"""The four predictors (cv, goal, sequence, mps) on synthetic tasks with known answers."""

import itertools
import math

import numpy as np
import pytest

from humans.episodes import Episode, Goal, Walk
from humans.errors import HumansError
from humans.prediction import _walks
from humans.prediction.base import Prediction, make_predictor, predictor_names
from humans.prediction.cv import CvConfig, CvPredictor
from humans.prediction.goal import GoalPredictor
from humans.prediction.mps import COMPONENTS, MpsPredictor, simplex_grid
from humans.prediction.sequence import SequencePredictor
from humans.trajectory import Trajectory

RATE_HZ = 10.0
SPEED_M_S = 1.4
# rack, table, line-upstream, line-downstream: 3.2 to 5.7 m apart
GOALS = (Goal("rack", 0.0, 0.0), Goal("table", 4.0, 0.0), Goal("line-upstream", 5.0, 3.5),
         Goal("line-downstream", 0.5, 4.0))
CYCLE = {0: 1, 1: 2, 2: 3, 3: 0}


def _on_grid(t_s: float) -> float:
    return round(t_s * RATE_HZ) / RATE_HZ


def _arc(a: np.ndarray, b: np.ndarray, bend: float, u: np.ndarray) -> np.ndarray:
    """Points at fractions u of the path length along the circular arc from a to b whose
    sagitta is |bend| times the chord (0: the straight line), bulging to the left when
    bend > 0 and to the right when bend < 0."""
    chord = b - a
    if bend == 0.0:
        return a + u[:, None] * chord
    c, side = float(np.linalg.norm(chord)), math.copysign(1.0, bend)
    sagitta = abs(bend) * c
    radius = (c**2 / 4 + sagitta**2) / (2 * sagitta)
    half = math.asin(c / (2 * radius))
    normal = side * np.array([-chord[1], chord[0]]) / c
    centre = a + chord / 2 - normal * (radius - sagitta)
    start = math.atan2(*(a - centre)[::-1])
    angle = start - side * 2 * half * u  # a left bulge runs clockwise about the centre
    return centre + radius * np.stack([np.cos(angle), np.sin(angle)], axis=1)


def _arc_length(a: np.ndarray, b: np.ndarray, bend: float) -> float:
    c = float(np.linalg.norm(b - a))
    if bend == 0.0:
        return c
    radius = (c**2 / 4 + (bend * c) ** 2) / (2 * abs(bend) * c)
    return 2 * radius * math.asin(c / (2 * radius))


def make_episode(rng: np.random.Generator, follow_cycle: float = 1.0, walks: int = 8,
                 dwell_s: tuple[float, float] = (2.0, 6.0), speed_spread: float = 0.0,
                 bend: tuple[float, float] = (0.0, 0.0), name: str = "synthetic") -> Episode:
    """Dwell at a random goal, then ``walks`` walks along arcs (bend drawn from ``bend``) at
    about 1.4 m/s (times 1 +- ``speed_spread``; each walk's duration on the 10 Hz grid, so
    every arrival is a sample) with dwells drawn from ``dwell_s``; the next goal is the
    cycle's with probability ``follow_cycle``, else one of the two others."""
    goal = int(rng.integers(len(GOALS)))
    points = np.array([g.xy_m for g in GOALS])
    t_knots, pieces, walk_list = [0.0], [], []
    t = _on_grid(rng.uniform(*dwell_s))
    pieces.append((0.0, t, goal, goal, 0.0))
    for _ in range(walks):
        nxt = CYCLE[goal]
        if rng.random() >= follow_cycle:
            nxt = int(rng.choice([g for g in range(len(GOALS)) if g not in (goal, CYCLE[goal])]))
        speed = SPEED_M_S * (1.0 + speed_spread * rng.uniform(-1.0, 1.0))
        curve = float(rng.uniform(*bend))
        duration = max(_on_grid(_arc_length(points[goal], points[nxt], curve) / speed), 0.1)
        pieces.append((t, t + duration, goal, nxt, curve))
        walk_list.append(Walk(goal, nxt, t, t + duration))
        t += duration
        dwell = _on_grid(rng.uniform(*dwell_s))
        pieces.append((t, t + dwell, nxt, nxt, 0.0))
        t += dwell
        goal = nxt
    t_knots = np.arange(round(t * RATE_HZ) + 1) / RATE_HZ
    xy = np.zeros((len(t_knots), 2))
    for lo, hi, a, b, curve in pieces:
        inside = (t_knots >= lo - 1e-9) & (t_knots <= hi + 1e-9)
        u = np.clip((t_knots[inside] - lo) / (hi - lo), 0.0, 1.0)
        xy[inside] = _arc(points[a], points[b], curve, u) if a != b else points[a]
    return Episode(Trajectory("person", t_knots, xy, name), GOALS, tuple(walk_list))


def make_episodes(seed: int, count: int, **kwargs) -> list[Episode]:
    rng = np.random.default_rng(seed)
    return [make_episode(rng, name=f"synthetic-{k}", **kwargs) for k in range(count)]


def line_history(speed_m_s: float, duration_s: float, rate_hz: float = RATE_HZ) -> Trajectory:
    t = np.arange(round(duration_s * rate_hz) + 1) / rate_hz
    heading = np.array([0.6, 0.8])
    return Trajectory("line", t, np.array([1.0, -2.0]) + speed_m_s * t[:, None] * heading)


def circle_positions(radius_m: float, speed_m_s: float, t_s: np.ndarray) -> np.ndarray:
    angle = speed_m_s / radius_m * t_s
    return radius_m * np.stack([np.cos(angle), np.sin(angle)], axis=1)


def ade(predictor, episodes: list[Episode], horizons_s: tuple[float, ...],
        query_every_s: float = 0.5, min_history_s: float = 1.0) -> dict[float, float]:
    """Mean over the queries (those whose future is known up to the horizon) of the mean
    error over the prediction times up to the horizon."""
    h_max = max(horizons_s)
    per_horizon: dict[float, list[float]] = {h: [] for h in horizons_s}
    for episode in episodes:
        t, end = episode.trajectory.t_s, episode.trajectory.t_s[-1]
        for t_q in np.arange(t[0] + min_history_s, end - 0.1 + 1e-9, query_every_s):
            history = episode.history(t_q)
            prediction = predictor.predict(history, h_max, 0.1)
            truth = episode.trajectory.position_at(history.t_s[-1] + prediction.t_s)
            errors = np.linalg.norm(prediction.mean_m - truth, axis=1)
            for h, values in per_horizon.items():
                if history.t_s[-1] + h <= end + 1e-9:
                    values.append(float(errors[prediction.t_s <= h + 1e-9].mean()))
    return {h: float(np.mean(v)) for h, v in per_horizon.items()}


def check_prediction(prediction: Prediction, horizon_s: float, step_s: float) -> None:
    np.testing.assert_allclose(prediction.t_s, np.arange(1, round(horizon_s / step_s) + 1)
                               * step_s)
    assert np.isfinite(prediction.mean_m).all() and np.isfinite(prediction.cov_m2).all()
    np.testing.assert_allclose(prediction.cov_m2, np.swapaxes(prediction.cov_m2, 1, 2),
                               atol=1e-12)
    assert (np.linalg.eigvalsh(prediction.cov_m2) >= -1e-12).all()


@pytest.fixture(scope="module")
def cycle_data() -> dict[str, list[Episode]]:
    """Gently curved walks at 1 to 1.8 m/s, dwells of 2-6 s, the cycle followed 85 % of the
    time."""
    kwargs = {"follow_cycle": 0.85, "speed_spread": 0.3, "bend": (-0.1, 0.1)}
    return {"train": make_episodes(1, 30, **kwargs), "validation": make_episodes(2, 8, **kwargs),
            "test": make_episodes(3, 8, **kwargs)}


@pytest.fixture(scope="module")
def fitted(cycle_data) -> dict[str, object]:
    out = {}
    for name in predictor_names():
        predictor = make_predictor(name)
        predictor.fit(cycle_data["train"], cycle_data["validation"])
        out[name] = predictor
    return out


# --- registry and the shape of every prediction -------------------------------------------

def test_every_predictor_is_registered_and_built_by_name():
    assert set(predictor_names()) >= {"cv", "goal", "sequence", "mps"}
    for name, cls in [("cv", CvPredictor), ("goal", GoalPredictor),
                      ("sequence", SequencePredictor), ("mps", MpsPredictor)]:
        predictor = make_predictor(name)
        assert isinstance(predictor, cls) and predictor.name == name


def test_structure_aware_predictors_must_be_fitted_first():
    history = line_history(1.4, 2.0)
    for name in ("goal", "sequence", "mps"):
        with pytest.raises(HumansError, match="not fitted"):
            make_predictor(name).predict(history)


def _odd_histories(episode: Episode) -> list[Trajectory]:
    walk = episode.walks[1]
    mid_walk = episode.trajectory.between(walk.depart_s + 0.5, walk.depart_s + 1.5)
    far = Trajectory("far", [0.0, 0.1, 0.2], [[20.0, 20.0], [20.1, 20.0], [20.2, 20.0]])
    return [episode.history(walk.depart_s - 1.0), episode.history(walk.depart_s + 1.0),
            episode.history(walk.arrive_s), episode.history(0.1), mid_walk, far]


def test_predictions_have_the_requested_times_and_valid_covariances(fitted, cycle_data):
    for name, predictor in fitted.items():
        for history in _odd_histories(cycle_data["test"][0]):
            for horizon, step in [(10.0, 0.1), (3.0, 0.2), (0.5, 0.5)]:
                check_prediction(predictor.predict(history, horizon, step), horizon, step)
        assert predictor.predict(history).t_s[-1] == pytest.approx(10.0), name


def test_phase_is_dwelling_since_the_arrival_or_walking_since_the_departure():
    config = _walks.PhaseConfig()
    points = np.array([g.xy_m for g in GOALS])
    for episode in make_episodes(5, 3, speed_spread=0.3, bend=(-0.2, 0.2)):
        walks = episode.walks
        for t in episode.trajectory.t_s[5::3]:
            phase = _walks.locate(episode.history(t), points, config, SPEED_M_S)
            walk = episode.walk_at(t)
            if walk is not None and t >= walk.depart_s + 0.1 - 1e-9:
                assert (phase.dwelling, phase.goal) == (False, walk.start_goal), t
                assert phase.since_s == pytest.approx(walk.depart_s)
            done = [w for w in walks if w.depart_s <= t]
            if walk is None and done and t >= done[-1].arrive_s + 0.3 - 1e-9:
                assert (phase.dwelling, phase.goal) == (True, done[-1].end_goal), t
                assert phase.since_s == pytest.approx(done[-1].arrive_s)


# --- cv ---------------------------------------------------------------------------------------

def test_cv_predicts_a_straight_constant_speed_walk_exactly():
    history = line_history(1.4, 3.0)
    prediction = CvPredictor().predict(history, 10.0, 0.1)
    heading = np.array([0.6, 0.8])
    truth = history.end_m + 1.4 * prediction.t_s[:, None] * heading
    np.testing.assert_allclose(prediction.mean_m, truth, atol=1e-9)
    assert np.linalg.norm(prediction.mean_at(5.0) - (history.end_m + 7.0 * heading)) < 1e-3


def test_cv_standing_is_a_fixed_point():
    history = Trajectory("still", np.arange(20) * 0.1, np.tile([2.0, -1.0], (20, 1)))
    prediction = CvPredictor().predict(history)
    np.testing.assert_allclose(prediction.mean_m, np.tile([2.0, -1.0], (100, 1)), atol=1e-12)


def circle_cv_error_m(radius_m: float, speed_m_s: float, window_s: float,
                      t_s: np.ndarray) -> np.ndarray:
    """cv's error t_s ahead on z(t) = R e^{i w t} (w = v / R), sampled at 10 Hz. The
    least-squares velocity over the window's samples (offsets s_k from their mean time t_c)
    is kappa v(t_c), kappa = sum s_k sin(w s_k) / (w sum s_k^2): the tangent velocity at the
    window's middle, slightly shortened. So z_now + kappa i w z_c t misses z(now + t) by
    R |1 + i kappa w t e^{-i w (now - t_c)} - e^{i w t}|."""
    omega = speed_m_s / radius_m
    s = np.arange(round(window_s * RATE_HZ) + 1) / RATE_HZ
    s = s - s.mean()
    kappa = np.sum(s * np.sin(omega * s)) / (omega * np.sum(s**2))
    lag = omega * window_s / 2
    return radius_m * np.abs(1 + 1j * kappa * omega * t_s * np.exp(-1j * lag)
                             - np.exp(1j * omega * t_s))


@pytest.mark.parametrize("radius_m", [3.0, 10.0])
def test_cv_error_on_a_circle_is_the_analytic_chord_error(radius_m):
    t = np.arange(41) / RATE_HZ
    history = Trajectory("circle", t, circle_positions(radius_m, 1.4, t))
    prediction = CvPredictor(CvConfig(window_s=0.5)).predict(history, 10.0, 0.1)
    truth = circle_positions(radius_m, 1.4, t[-1] + prediction.t_s)
    errors = np.linalg.norm(prediction.mean_m - truth, axis=1)
    np.testing.assert_allclose(errors, circle_cv_error_m(radius_m, 1.4, 0.5, prediction.t_s),
                               rtol=1e-9, atol=1e-9)
    assert errors[49] > 0.1  # 5 s ahead the circle has bent away by decimetres


def test_cv_covariance_grows_with_the_horizon_fitted_to_its_errors():
    """On a circle every query has the same errors e_k: the fit of e_k^2 / 2 by
    s_0^2 + s_v^2 t_k^2 (weights n_k, the queries that see t_k) wants s_0^2 < 0, so s_0 = 0
    and s_v^2 = sum n_k (e_k^2 / 2) t_k^2 / sum n_k t_k^4."""
    t = np.arange(1201) / RATE_HZ
    circle = Trajectory("circle", t, circle_positions(20.0, 1.4, t))
    cv = CvPredictor()
    cv.fit([Episode(circle, GOALS, ())], [])
    t_k = np.arange(1, 101) * 0.1
    half_sq = 0.5 * circle_cv_error_m(20.0, 1.4, 0.5, t_k) ** 2
    queries = np.arange(1.0, t[-1], 0.5)
    n = np.array([(queries + x <= t[-1] + 1e-9).sum() for x in t_k])
    assert cv.sigma0_m == 0.0
    assert cv.sigma_speed_m_s**2 == pytest.approx(np.sum(n * half_sq * t_k**2)
                                                  / np.sum(n * t_k**4), rel=1e-6)
    cov = cv.predict(circle.between(0.0, 10.0)).cov_m2
    assert (np.diff(cov[:, 0, 0]) > 0).all()
    np.testing.assert_allclose(cov[:, 0, 0], cov[:, 1, 1])
    np.testing.assert_allclose(cov[:, 0, 1], 0.0)


# --- goal -------------------------------------------------------------------------------------

@pytest.mark.parametrize("bend", [0.0, 0.2])
def test_goal_classifies_straight_and_arc_walks_and_predicts_them_to_the_goal(bend):
    kwargs = {"follow_cycle": 0.5, "bend": (bend, bend)}
    goal = GoalPredictor()
    goal.fit(make_episodes(11, 12, **kwargs), [])
    points = np.array([g.xy_m for g in GOALS])
    for episode in make_episodes(12, 4, **kwargs):
        for walk in episode.walks:
            history = episode.history(walk.depart_s + 0.3 * walk.duration_s)
            probabilities = goal.goal_probabilities(history)
            assert probabilities.sum() == pytest.approx(1.0)
            assert probabilities[walk.end_goal] > 0.9
            prediction = goal.predict(history, 10.0, 0.1)
            assert np.linalg.norm(prediction.mean_m[-1] - points[walk.end_goal]) < 0.05
            arrived = prediction.t_s >= walk.arrive_s - history.t_s[-1]
            assert np.linalg.norm(prediction.mean_m[arrived] - points[walk.end_goal],
                                  axis=1).max() < 0.05


def test_goal_predicts_her_to_stay_while_she_dwells():
    goal = GoalPredictor()
    goal.fit(make_episodes(11, 6, follow_cycle=0.5), [])
    episode = make_episodes(12, 1, follow_cycle=0.5)[0]
    walk = episode.walks[2]
    history = episode.history(walk.arrive_s + 1.0)
    np.testing.assert_allclose(goal.goal_probabilities(history), np.eye(4)[walk.end_goal])
    prediction = goal.predict(history)
    np.testing.assert_allclose(prediction.mean_m, np.tile(GOALS[walk.end_goal].xy_m, (100, 1)),
                               atol=1e-9)


# --- sequence ---------------------------------------------------------------------------------

def _transition_counts(episodes: list[Episode]) -> np.ndarray:
    counts = np.zeros((4, 4))
    for episode in episodes:
        sequence = episode.goal_sequence
        for a, b in itertools.pairwise(sequence):
            counts[a, b] += 1
    return counts


def test_sequence_learns_the_cycle_with_add_one_smoothing_and_predicts_the_next_goal():
    train = make_episodes(21, 10, follow_cycle=1.0)
    sequence = SequencePredictor()
    sequence.fit(train, [])
    n = _transition_counts(train).sum(axis=1)
    expected = np.ones((4, 4)) / (n[:, None] + 4)
    for c, nxt in CYCLE.items():
        expected[c, nxt] = (n[c] + 1) / (n[c] + 4)
    np.testing.assert_allclose(sequence.transition_probabilities, expected, rtol=1e-12)
    points = np.array([g.xy_m for g in GOALS])
    for episode in make_episodes(22, 2, follow_cycle=1.0):
        for walk in episode.walks[:-1]:
            # dwelt 1 s: she leaves within 5 s and any walk takes under 4.1 s, so 10 s ahead
            # every component of the mixture stands at its goal
            history = episode.history(walk.arrive_s + 1.0)
            final = sequence.predict(history, 10.0, 0.1).mean_m[-1]
            p = sequence.transition_probabilities[walk.end_goal]
            np.testing.assert_allclose(final, p @ points, atol=1e-9)
            miss = (1 - p[CYCLE[walk.end_goal]]) * 6.0
            assert np.linalg.norm(final - points[CYCLE[walk.end_goal]]) < miss


def test_sequence_keeps_her_at_the_goal_until_the_dwell_time_is_up():
    # every training dwell lasts 4 s: after 1 s she stays exactly 3 s more
    sequence = SequencePredictor()
    sequence.fit(make_episodes(23, 5, follow_cycle=1.0, dwell_s=(4.0, 4.0)), [])
    episode = make_episodes(24, 1, follow_cycle=1.0, dwell_s=(4.0, 4.0))[0]
    walk = episode.walks[1]
    history = episode.history(walk.arrive_s + 1.0)
    remaining, beyond = sequence.remaining_dwell_s(walk.end_goal, 1.0, 10.0)
    np.testing.assert_allclose(remaining, 3.0)
    assert beyond == 0.0
    prediction = sequence.predict(history, 10.0, 0.1)
    still = prediction.t_s <= 3.0 + 1e-9
    np.testing.assert_allclose(prediction.mean_m[still] - GOALS[walk.end_goal].xy_m, 0.0,
                               atol=1e-9)
    assert np.linalg.norm(prediction.mean_m[~still][0] - GOALS[walk.end_goal].xy_m) > 0.05


# --- mps --------------------------------------------------------------------------------------

def test_mps_weights_favour_cv_short_and_the_task_structure_long(fitted):
    weights = fitted["mps"].weights
    assert weights.components == COMPONENTS == ("cv", "goal", "sequence")
    t = weights.t_s
    for phase, w in weights.by_phase.items():
        assert w.shape == (len(t), 3)
        np.testing.assert_allclose(w.sum(axis=1), 1.0)
        assert (w >= 0).all()
        assert w[t >= 5.0 - 1e-9, 1:].sum(axis=1).min() >= 0.9, phase
    walking = weights.by_phase["walking"]
    assert walking[0, 0] >= 0.2
    assert walking[0, 0] > walking[t >= 5.0 - 1e-9, 0].max() + 0.15
    assert weights.by_phase["dwelling"][t >= 5.0 - 1e-9, 2].min() >= 0.8


def test_mps_beats_cv_on_held_out_episodes(fitted, cycle_data):
    horizons = (1.0, 2.0, 3.0, 5.0)
    errors = {name: ade(fitted[name], cycle_data["test"], horizons) for name in ("cv", "mps")}
    assert errors["mps"][1.0] <= errors["cv"][1.0]
    for h in (2.0, 3.0, 5.0):
        assert errors["mps"][h] < errors["cv"][h], h


def test_simplex_grid_covers_the_simplex():
    grid = simplex_grid(0.05)
    assert len(grid) == 231  # C(22, 2)
    np.testing.assert_allclose(grid.sum(axis=1), 1.0)
    assert (grid >= 0).all() and len(np.unique(np.round(grid, 9), axis=0)) == 231
