"""A person's task in the workstation: goals, the walks between them, and the whole trace.

An :class:`Episode` is what a person did in one trial: a uniformly sampled
:class:`~humans.trajectory.Trajectory` over the whole task, the task's goal locations, and the
walks it is made of. Walk k leaves goal ``start_goal`` at ``depart_s`` and reaches
``end_goal`` at ``arrive_s``; between the arrival of one walk and the departure of the next
the person dwells at that goal (working there). Predictors learn from episodes and are
evaluated on them; playback produces them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from humans.errors import DataError
from humans.trajectory import FloatArray, Trajectory


@dataclass(frozen=True)
class Goal:
    """A place where the person works, in W (m)."""

    name: str
    x_m: float
    y_m: float

    @property
    def xy_m(self) -> FloatArray:
        return np.array([self.x_m, self.y_m])


@dataclass(frozen=True)
class Walk:
    """One goal-directed walk inside an episode (indices into the episode's goals)."""

    start_goal: int
    end_goal: int
    depart_s: float
    arrive_s: float
    source: str = ""          # the recording the walk replays, if it replays one

    @property
    def duration_s(self) -> float:
        return self.arrive_s - self.depart_s


@dataclass(frozen=True)
class Episode:
    """One trial of one person: the trace, the goals, the walks in time order."""

    trajectory: Trajectory
    goals: tuple[Goal, ...]
    walks: tuple[Walk, ...]

    def __post_init__(self) -> None:
        where = self.trajectory.source or "<episode>"
        for k, walk in enumerate(self.walks):
            for index in (walk.start_goal, walk.end_goal):
                if not 0 <= index < len(self.goals):
                    raise DataError(f"{where}: walk {k}: goal index {index} is not one of "
                                    f"the {len(self.goals)} goals")
            if not walk.arrive_s > walk.depart_s:
                raise DataError(f"{where}: walk {k}: arrive_s must be after depart_s")
            if k and walk.depart_s < self.walks[k - 1].arrive_s - 1e-9:
                raise DataError(f"{where}: walk {k} departs before walk {k - 1} arrives")

    @property
    def goal_points_m(self) -> FloatArray:
        """Goal positions (G, 2) in W."""
        return np.array([g.xy_m for g in self.goals]).reshape(-1, 2)

    @property
    def goal_sequence(self) -> tuple[int, ...]:
        """The goals in the order visited: the first walk's start, then every arrival."""
        if not self.walks:
            return ()
        return (self.walks[0].start_goal, *(w.end_goal for w in self.walks))

    def walk_at(self, t_s: float) -> Walk | None:
        """The walk under way at ``t_s``, or None while the person dwells (or before/after)."""
        for walk in self.walks:
            if walk.depart_s <= t_s < walk.arrive_s:
                return walk
        return None

    def history(self, t_s: float) -> Trajectory:
        """What an observer has seen by ``t_s``: the samples up to and including it."""
        t = self.trajectory.t_s
        last = int(np.searchsorted(t, t_s + 1e-9, side="right"))
        traj = self.trajectory
        return Trajectory(traj.agent_id, t[:max(last, 2)], traj.xy_m[:max(last, 2)],
                          traj.source)
