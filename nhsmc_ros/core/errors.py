"""Errors of the core that a user causes (as distinct from bugs)."""


class ConfigError(ValueError):
    """An invalid configuration: a parameter, a parameter file, a scenario or a launch
    argument; the message names what is wrong (exit code 2 in the nodes and the CLI)."""


class ParameterError(ConfigError):
    """A bad parameter value: `name` is the parameter (as the caller knows it), `problem` what
    is wrong with it."""

    def __init__(self, name: str, problem: str) -> None:
        super().__init__(f"{name} {problem}")
        self.name, self.problem = name, problem

    def renamed(self, prefix: str) -> "ParameterError":
        return ParameterError(prefix + self.name, self.problem)
