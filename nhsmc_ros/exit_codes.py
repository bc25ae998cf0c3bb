"""One exit-code map for the CLI and the nodes: 0 success, 2 a bad argument, parameter or
configuration (the user can fix the call), 1 a failure (an unusable input file, I/O, a crash).
A bug is never reported as a configuration problem: it keeps its traceback."""

from __future__ import annotations

from .core.errors import ConfigError
from .mcap_io.errors import BagError
from .outputs import OutputError

OK, FAILURE, USAGE = 0, 1, 2


def classify(exc: BaseException) -> tuple[int, str] | None:
    """(exit code, one-line message) for an error the user caused; None for a bug."""
    if isinstance(exc, ConfigError):
        return USAGE, str(exc)
    if isinstance(exc, OutputError):
        return (USAGE if exc.bad_argument else FAILURE), str(exc)
    if isinstance(exc, BagError):
        return FAILURE, str(exc)
    if isinstance(exc, OSError):
        return FAILURE, f"{exc.filename or 'I/O error'}: {exc.strerror or exc}"
    if type(exc).__name__ in ("ParameterException", "NameValidationException",
                              "InvalidParameterValueException", "InvalidParameterTypeException",
                              "ParameterAlreadyDeclaredException"):
        return USAGE, str(exc)  # rclpy's, for a parameter or name given on the command line
    return None
