"""Typed errors of the robot software."""


class NavstackError(Exception):
    """Base class of every error raised on purpose by navstack."""


class ConfigError(NavstackError, ValueError):
    """A configuration value is missing, of the wrong type, or out of range.

    The message names the source (file), the key and what was expected, in one line.
    """


class PlanningError(NavstackError):
    """A planner could not produce a plan; the subclass says why."""


class StartOccupied(PlanningError):
    """The start cell is lethal (inside an obstacle or its inflation)."""


class GoalOccupied(PlanningError):
    """The goal cell is lethal."""


class OutsideMap(PlanningError):
    """The start or the goal lies outside the costmap."""


class NoValidPathCouldBeFound(PlanningError):
    """Start and goal are free but not connected through free cells."""
