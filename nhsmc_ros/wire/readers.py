"""Decode or drop: the one way every node reads a JointState or a trajectory window.

A reader returns the decoded values, or a `Drop` naming why the message is unusable (the node
counts it): the layout the reader knows (the peer node's own) is unpacked in one step, anything
else is decoded and checked field by field."""

from __future__ import annotations

import math
import struct
from typing import NamedTuple, Sequence

import numpy as np

from ..core.session import Window
from .cdr import (CdrError, JointStateEncoder, JointTrajectoryEncoder, decode_joint_state,
                  decode_joint_trajectory)

DECODE_ERRORS = (CdrError, UnicodeDecodeError, struct.error)


class Drop(NamedTuple):
    reason: str
    detail: str = ""


def name_indices(names: tuple[str, ...], wanted: Sequence[str],
                 cache: dict[tuple[str, ...], list[int] | None]) -> list[int] | None:
    """Positions of `wanted` in a message's `names` (any order, extra names allowed), or None
    if one is missing or a name repeats; memoised per distinct `names`."""
    if names not in cache:
        if len(cache) >= 64:
            cache.clear()
        pos = {n: i for i, n in enumerate(names)}
        cache[names] = ([pos[n] for n in wanted]
                        if len(pos) == len(names) and all(n in pos for n in wanted) else None)
    return cache[names]


def _match(names: tuple[str, ...], wanted: Sequence[str],
           cache: dict[tuple[str, ...], list[int] | None]) -> list[int] | Drop:
    if not names:
        return Drop("empty")
    idx = name_indices(names, wanted, cache)
    if idx is None:
        return Drop("wrong_names", f"got {list(names)}, need {list(wanted)}")
    return idx


FIELDS = ("position", "velocity", "effort")


class JointStateReader:
    """sensor_msgs/JointState -> (stamp ns, values of `fields` for the joints `names`, field
    after field), or a Drop (malformed, empty, wrong_names, wrong_size, non_finite)."""

    def __init__(self, names: Sequence[str], fields: Sequence[str]) -> None:
        self.names = tuple(names)
        self.fields = tuple(fields)
        n = len(self.names)
        n_p, n_v, n_e = (n if f in self.fields else 0 for f in FIELDS)
        self._fast = JointStateEncoder(self.names, n_p, n_v, n_e)
        self._cache: dict[tuple[str, ...], list[int] | None] = {}

    def read(self, data: bytes) -> tuple[int, list[float]] | Drop:
        fast = self._fast.decode(data)
        if fast is not None:
            stamp, values = fast[0], list(fast[1])
        else:
            try:
                stamp, names, *arrays = decode_joint_state(data)
            except DECODE_ERRORS as exc:
                return Drop("malformed", str(exc))
            idx = _match(names, self.names, self._cache)
            if isinstance(idx, Drop):
                return idx
            chosen = [arrays[FIELDS.index(f)] for f in self.fields]
            if any(len(a) != len(names) for a in chosen):
                return Drop("wrong_size", ", ".join(
                    f"{len(a)} {f}s" for a, f in zip(chosen, self.fields))
                    + f" for {len(names)} names")
            values = [float(a[i]) for a in chosen for i in idx]
        if not all(map(math.isfinite, values)):
            return Drop("non_finite")
        return stamp, values


class WindowReader:
    """trajectory_msgs/JointTrajectory -> a Window of the outputs `names` (columns in that
    order), or a Drop (malformed, empty, wrong_names, wrong_size, non_finite)."""

    def __init__(self, names: Sequence[str]) -> None:
        self.names = tuple(names)
        self._layout: JointTrajectoryEncoder | None = None
        self._valid_sizes: np.ndarray | None = None
        self._cache: dict[tuple[str, ...], list[int] | None] = {}

    def read(self, data: bytes) -> Window | Drop:
        tr = self._layout.decode(data) if self._layout is not None else None
        if tr is None:
            try:
                tr = decode_joint_trajectory(data)
            except DECODE_ERRORS as exc:
                return Drop("malformed", str(exc))
            self._layout = JointTrajectoryEncoder.layout_of(tr)
        names = tr.joint_names
        if names and not len(tr.sizes):
            return Drop("empty")
        idx = _match(names, self.names, self._cache)
        if isinstance(idx, Drop):
            return idx
        n, sizes = len(names), tr.sizes
        if sizes is not self._valid_sizes:  # a known layout's windows share one sizes array
            if ((sizes[:, 0] != n).any() or ((sizes[:, 1] != 0) & (sizes[:, 1] != n)).any()
                    or ((sizes[:, 2] != 0) & (sizes[:, 2] != n)).any()):
                return Drop("wrong_size")
            self._valid_sizes = sizes
        pos, vel = tr.positions, tr.velocities
        acc = tr.accelerations if vel is not None else None
        if idx != list(range(n)):
            pos = pos[:, idx]
            vel = None if vel is None else vel[:, idx]
            acc = None if acc is None else acc[:, idx]
        if not all(a is None or np.isfinite(a).all() for a in (pos, vel, acc)):
            return Drop("non_finite")
        return Window(tr.stamp_ns, tr.time_from_start_ns, pos, vel, acc)
