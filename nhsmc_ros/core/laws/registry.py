"""The one map of `controller.law` to its law (core/laws/base.py `Law`)."""

from __future__ import annotations

from typing import Any

from ..errors import ParameterError
from ..specs import ParamSpec
from .base import Law

_LAWS: dict[str, type[Law]] = {}


def register(law: type[Law]) -> type[Law]:
    """Add a law under its name (a class decorator); a second law of the same name is an
    error."""
    known = _LAWS.get(law.name)
    if known is not None and known is not law:
        raise ValueError(f"a law named {law.name!r} is registered already ({known.__module__})")
    _LAWS[law.name] = law
    return law


def unregister(name: str) -> None:
    """Remove a law (a test's own law, after the test)."""
    _LAWS.pop(name, None)


def names() -> tuple[str, ...]:
    """The values of `controller.law`, in registration order."""
    return tuple(_LAWS)


def law(name: str) -> type[Law]:
    try:
        return _LAWS[name]
    except KeyError:
        raise ParameterError("law", f"must be one of {names()}, got {name!r}") from None


def law_of(gains: Any) -> type[Law]:
    """The law whose gains `gains` are."""
    for entry in _LAWS.values():
        if type(gains) is entry.gains_type:
            return entry
    raise ParameterError("law", f"no registered law has gains of type {type(gains).__name__}")


def specs() -> tuple[ParamSpec, ...]:
    """Every registered law's parameters, each once, in registration order."""
    out: dict[str, ParamSpec] = {}
    for entry in _LAWS.values():
        for spec in entry.specs:
            out.setdefault(spec.name, spec)
    return tuple(out.values())
