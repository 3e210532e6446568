"""Typed errors of the human-motion package."""


class HumansError(Exception):
    """Base class of every error raised on purpose by humans."""


class DataError(HumansError, ValueError):
    """A trajectory file or value is malformed: missing columns, NaN, time running backwards,
    a wrong unit, too few samples.

    The message names the file (and the row or agent where it applies), the field and what
    was expected, in one line.
    """
