"""Errors a user sees. Each is one line that names what is wrong and where."""


class UserError(Exception):
    """A problem with the user's input (config, data, command line). Printed as one line."""


class ConfigError(UserError):
    """A config file is wrong: the message names the file, the key path, the value and what was expected."""


class DataError(UserError):
    """A data set or log is unusable: the message names the file, the column or row and the problem."""
