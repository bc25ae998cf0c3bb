"""What a reader found wrong with a file and what it could not use: every result computed from a
damaged file carries it."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

MAX_PROBLEMS = 20


@dataclass
class Loss:
    """Messages of one topic that were not used: a count (None = unknown) and a log-time range."""

    messages: int | None = 0
    first_ns: int | None = None
    last_ns: int | None = None

    def add(self, n: int | None, first_ns: int | None, last_ns: int | None) -> None:
        self.messages = None if n is None or self.messages is None else self.messages + n
        if first_ns is not None:
            self.first_ns = first_ns if self.first_ns is None else min(self.first_ns, first_ns)
        if last_ns is not None:
            self.last_ns = last_ns if self.last_ns is None else max(self.last_ns, last_ns)


@dataclass
class Integrity:
    """Problems found (one line each) and messages lost, per topic."""

    problems: list[str] = field(default_factory=list)
    lost: dict[str, Loss] = field(default_factory=dict)
    more: int = 0

    def problem(self, text: str) -> None:
        if text in self.problems:
            return
        if len(self.problems) < MAX_PROBLEMS:
            self.problems.append(text)
        else:
            self.more += 1

    def lose(self, topic: str, n: int | None, first_ns: int | None = None,
             last_ns: int | None = None) -> None:
        if n == 0:
            return
        self.lost.setdefault(topic, Loss()).add(n, first_ns, last_ns)

    @property
    def whole(self) -> bool:
        return not self.problems and not self.lost

    def lost_count(self) -> int | None:
        counts = [loss.messages for loss in self.lost.values()]
        return None if None in counts else sum(c for c in counts if c is not None)

    def as_dict(self) -> dict[str, Any] | None:
        """None for a whole file, else the problems and the losses per topic (JSON-ready)."""
        if self.whole:
            return None
        return {"problems": self.problems + ([f"... and {self.more} more"] if self.more else []),
                "lost_messages": self.lost_count(),
                "lost": {t: {"messages": loss.messages, "first_log_ns": loss.first_ns,
                             "last_log_ns": loss.last_ns} for t, loss in sorted(self.lost.items())}}

    def describe(self) -> str:
        """One line for a warning."""
        n = self.lost_count()
        lost = ("an unknown number of messages" if n is None else f"{n} message(s)")
        topics = ", ".join(sorted(self.lost)) or "none"
        first = self.problems[0] if self.problems else "messages unusable"
        extra = len(self.problems) - 1 + self.more
        return (f"{first}{f' (+{extra} more problem(s))' if extra > 0 else ''}; "
                f"{lost} not used (topics: {topics})")
