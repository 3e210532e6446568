"""The scenario seam, after dm_control's split of Task and Environment (dm_control/rl/control.py).

A scenario is one kind of trial in the simulated workstation. It owns a :class:`ClosedLoop`
(the world, the robot's body and its software below the policy) and, per episode:

* ``initialize_episode(rng)`` builds the episode from the trial's generator (belt schedule,
  people, the robot's software): a trial is reproducible from its seed;
* every control cycle of the loop, ``before_step(t_s)`` moves the world's scripted parts
  (people) and checks safety against the truth, ``observe(t_s, estimate_w)`` gives what the
  robot perceives, ``act(observation)`` is the built-in policy (the executive) that returns the
  body twist in R - an environment such as the PettingZoo one may act instead - and
  ``after_step`` records the cycle;
* ``done()`` ends the episode; one still under way at ``horizon_s`` (simulated time) is ended
  by ``end_episode(t_s, reason)``, so no run is left running;
* ``metrics()`` are the trial's figures.

:func:`run_episode` drives any scenario to its end. Scenarios are registered by name and
imported only when asked for (the factory pulls in the whole navstack).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from navstack.geometry import Pose2D, Twist2D

if TYPE_CHECKING:
    from hrc.experiments.closed_loop import ClosedLoop, Commander


class Scenario(Protocol):
    loop: ClosedLoop
    horizon_s: float

    def initialize_episode(self, rng: np.random.Generator) -> None: ...

    def before_step(self, t_s: float) -> None: ...

    def observe(self, t_s: float, estimate_w: Pose2D) -> Any: ...

    def act(self, observation: Any) -> Twist2D: ...

    def after_step(self, t_s: float, estimate_w: Pose2D, twist_r: Twist2D) -> None: ...

    def done(self) -> bool: ...

    def end_episode(self, t_s: float, reason: str) -> None: ...

    def metrics(self) -> dict[str, Any]: ...


def control_cycle(scenario: Scenario,
                  policy: Callable[[Any], Twist2D] | None = None) -> Commander:
    """The loop's commander for one scenario: world first, then perceive, act, record."""
    act = policy or scenario.act

    def commander(t_s: float, estimate_w: Pose2D) -> Twist2D:
        scenario.before_step(t_s)
        twist_r = act(scenario.observe(t_s, estimate_w))
        scenario.after_step(t_s, estimate_w, twist_r)
        return twist_r

    return commander


def run_episode(scenario: Scenario, after_cycle: Callable[[], None] | None = None) -> None:
    """Step the scenario until it is done or its horizon is reached (then end it with that
    reason). ``after_cycle`` runs between each control cycle and the world's step: a copy of
    the scenario taken there goes on, when run again, exactly as this one would have."""
    loop = scenario.loop

    def stop() -> bool:
        if after_cycle is not None:
            after_cycle()
        return scenario.done()

    if not scenario.done():
        loop.run(scenario.horizon_s - loop.world.t_s, control_cycle(scenario), stop)
    if not scenario.done():
        scenario.end_episode(loop.world.t_s, f"the run's horizon of {scenario.horizon_s:.0f} s "
                                             f"was reached")


_REGISTRY: dict[str, tuple[str, str]] = {
    "factory": ("hrc.experiments.factory", "FactoryRun"),
    "shared_workspace": ("hrc.experiments.shared_workspace", "SharedWorkspaceRun"),
}


def scenario_names() -> tuple[str, ...]:
    return tuple(sorted(_REGISTRY))


def scenario_class(name: str) -> type:
    """The scenario registered as ``name`` (a KeyError naming the known ones if none)."""
    if name not in _REGISTRY:
        raise KeyError(f"scenario: expected one of {', '.join(scenario_names())}, got {name!r}")
    module, attribute = _REGISTRY[name]
    return getattr(importlib.import_module(module), attribute)


def make_scenario(name: str, *args: Any, **kwargs: Any) -> Scenario:
    return scenario_class(name)(*args, **kwargs)
