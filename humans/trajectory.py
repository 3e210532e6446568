"""One person's recorded or simulated walk: positions in W over time, and resampling.

A :class:`Trajectory` holds samples ``(t_k, x_k, y_k)`` with strictly increasing times (s) and
finite positions (m) in one planar frame. Resampling to a fixed rate f is linear interpolation
onto ``t_0 + k / f`` for ``k = 0 .. floor((t_N - t_0) f)``; speeds are finite differences of
consecutive samples, ``v_k = |p_{k+1} - p_k| / (t_{k+1} - t_k)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from humans.errors import DataError

FloatArray = NDArray[np.float64]


def _readonly(values: ArrayLike, shape_tail: tuple[int, ...]) -> FloatArray:
    array = np.array(values, dtype=float)
    array = array.reshape(-1, *shape_tail) if shape_tail else array.reshape(-1)
    array.flags.writeable = False
    return array


@dataclass(frozen=True)
class Trajectory:
    """Samples of one agent: times ``t_s`` (N,) in s, positions ``xy_m`` (N, 2) in m.

    ``source`` names where it came from (a file, a file and an agent id), for messages and
    provenance. Construction checks the invariants and raises :class:`DataError` naming it.
    """

    agent_id: str
    t_s: FloatArray
    xy_m: FloatArray
    source: str = ""

    def __post_init__(self) -> None:
        t = _readonly(self.t_s, ())
        xy = _readonly(self.xy_m, (2,))
        where = f"{self.source or '<trajectory>'}: agent {self.agent_id}"
        if len(t) != len(xy):
            raise DataError(f"{where}: {len(t)} times but {len(xy)} positions")
        if len(t) < 2:
            raise DataError(f"{where}: expected at least 2 samples, got {len(t)}")
        if not (np.isfinite(t).all() and np.isfinite(xy).all()):
            raise DataError(f"{where}: times and positions must be finite (no NaN or inf)")
        if not (np.diff(t) > 0.0).all():
            k = int(np.flatnonzero(np.diff(t) <= 0.0)[0]) + 1
            raise DataError(f"{where}: time must increase strictly; sample {k} "
                            f"(t = {t[k]:g} s) follows t = {t[k - 1]:g} s")
        object.__setattr__(self, "t_s", t)
        object.__setattr__(self, "xy_m", xy)

    def __len__(self) -> int:
        return len(self.t_s)

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0])

    @property
    def steps_m(self) -> FloatArray:
        """Distance (N-1,) walked between consecutive samples."""
        return np.hypot(*np.diff(self.xy_m, axis=0).T)

    @property
    def path_length_m(self) -> float:
        return float(self.steps_m.sum())

    @property
    def speeds_m_s(self) -> FloatArray:
        """Speed (N-1,) between consecutive samples."""
        return self.steps_m / np.diff(self.t_s)

    @property
    def mean_speed_m_s(self) -> float:
        """Path length over duration (standing included)."""
        return self.path_length_m / self.duration_s

    @property
    def start_m(self) -> FloatArray:
        return self.xy_m[0]

    @property
    def end_m(self) -> FloatArray:
        return self.xy_m[-1]

    def position_at(self, t_s: ArrayLike) -> FloatArray:
        """Positions (M, 2) at times (M,), linear between samples, held beyond the ends."""
        t = np.asarray(t_s, float).reshape(-1)
        return np.stack([np.interp(t, self.t_s, self.xy_m[:, 0]),
                         np.interp(t, self.t_s, self.xy_m[:, 1])], axis=1)

    def resampled(self, rate_hz: float) -> Trajectory:
        """The walk at a fixed rate, from its first sample (linear interpolation)."""
        if not (math.isfinite(rate_hz) and rate_hz > 0.0):
            raise DataError(f"{self.source or '<trajectory>'}: rate_hz: expected a number "
                            f"> 0 in Hz, got {rate_hz!r}")
        count = math.floor(self.duration_s * rate_hz + 1e-9) + 1
        t = self.t_s[0] + np.arange(count) / rate_hz
        if count < 2:
            raise DataError(f"{self.source or '<trajectory>'}: agent {self.agent_id}: "
                            f"{self.duration_s:g} s is too short to resample at {rate_hz:g} Hz")
        return Trajectory(self.agent_id, t, self.position_at(t), self.source)

    def between(self, t0_s: float, t1_s: float) -> Trajectory:
        """The samples with t0 <= t <= t1 (at least the two around them)."""
        keep = (self.t_s >= t0_s - 1e-9) & (self.t_s <= t1_s + 1e-9)
        index = np.flatnonzero(keep)
        if len(index) < 2:
            raise DataError(f"{self.source or '<trajectory>'}: agent {self.agent_id}: fewer "
                            f"than 2 samples in [{t0_s:g}, {t1_s:g}] s")
        return Trajectory(self.agent_id, self.t_s[index], self.xy_m[index], self.source)

    def shifted(self, dt_s: float) -> Trajectory:
        """The same walk with every time moved by ``dt_s``."""
        return Trajectory(self.agent_id, self.t_s + dt_s, self.xy_m, self.source)
