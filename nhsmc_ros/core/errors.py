"""Errors of the core that a user causes (as distinct from bugs)."""


class ConfigError(ValueError):
    """An invalid configuration: a parameter, a parameter file, a scenario or a launch
    argument; the message names what is wrong (exit code 2 in the nodes and the CLI)."""
