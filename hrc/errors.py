"""Errors the command line turns into one clear line and exit code 2."""

from humans.errors import HumansError
from navstack.errors import ConfigError, NavstackError


class UserError(Exception):
    """Bad input from the user: a value, a file or a combination of options."""


USER_ERRORS = (UserError, ConfigError, NavstackError, HumansError)
