"""Typed errors of the robot software."""


class NavstackError(Exception):
    """Base class of every error raised on purpose by navstack."""


class ConfigError(NavstackError, ValueError):
    """A configuration value is missing, of the wrong type, or out of range.

    The message names the source (file), the key and what was expected, in one line.
    """
