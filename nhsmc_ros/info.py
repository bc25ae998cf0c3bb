"""`nhsmc info`: what recordings hold (`mcap_io.info`) and the configuration they carry, in
short, as text or JSON."""

from __future__ import annotations

import datetime
from typing import Any

from .mcap_io.info import BagInfo
from .wire.configuration import METADATA_NAME, parse_configuration

SHORT_KEYS = ("system.type", "system.output", "controller.law", "controller.gain_units",
              "state_source", "plant.engine", "interface", "reference.type", "rate")
"""The parameters that say what a recorded node was, where it has them."""


def configuration(info: BagInfo) -> dict[str, dict[str, Any]]:
    """node -> its role and SHORT_KEYS, from the recorder's configuration metadata."""
    out: dict[str, dict[str, Any]] = {}
    for name, entries in info.metadata:
        if name != METADATA_NAME:
            continue
        for text in entries.values():
            config = parse_configuration(text)
            if config is not None:
                params = config["parameters"]
                out[config["node"]] = {"role": config.get("role"),
                                       **{k: params[k] for k in SHORT_KEYS if k in params}}
    return dict(sorted(out.items()))


def as_dict(info: BagInfo) -> dict[str, Any]:
    return {**info.as_dict(), "configuration": configuration(info)}


def _size(n: int | None) -> str:
    if n is None:
        return "-"
    if n < 1024:
        return f"{n} B"
    value = float(n)
    for unit in ("KiB", "MiB"):
        value /= 1024
        if value < 1024:
            return f"{value:.1f} {unit}"
    return f"{value / 1024:.2f} GiB"


def _time(ns: int | None) -> str:
    if ns is None:
        return "-"
    utc = datetime.datetime.fromtimestamp(ns // 10**9, datetime.timezone.utc)
    return f"{utc:%Y-%m-%d %H:%M:%S}.{ns % 10**9:09d} UTC ({ns // 10**9}.{ns % 10**9:09d})"


def text(info: BagInfo) -> str:
    """The `ros2 bag info` layout."""
    checked = {"summary": "from the summary (--verify checks it against the data)",
               "data": f"from the data: {info.note or 'the summary is unusable'}",
               "verified": "the data checked against the summary"}[info.checked]
    damage = info.integrity
    whole = "yes" if damage.whole else f"no: {damage.describe()}"
    lines = [f"File:          {info.path}",
             f"Size:          {_size(info.size)}",
             f"Storage:       mcap (profile {info.profile or '-'})",
             f"Duration:      {info.duration_s:.3f} s",
             f"Start:         {_time(info.start_ns)}",
             f"End:           {_time(info.end_ns)}",
             f"Messages:      {info.messages}",
             f"Chunks:        {info.chunks} ("
             + (", ".join(f"{k} {v}" for k, v in sorted(info.compression.items())) or "none")
             + f"), {_size(info.compressed_bytes)} stored of "
             f"{_size(info.uncompressed_bytes)}",
             f"Whole:         {whole} [{checked}]"]
    lines += [f"               damage: {p}" for p in damage.problems[1:]]
    width = max((len(t.topic) for t in info.topics), default=0)
    types = {t.topic: ", ".join(t.types) or "(no schema)" for t in info.topics}
    type_width = max(map(len, types.values()), default=0)
    lines.append("Topics:")
    for t in info.topics:
        rate = info.rate_hz(t)
        size = f" | {_size(t.bytes)}" if t.bytes is not None else ""
        lines.append(f"  {t.topic:<{width}} | {types[t.topic]:<{type_width}} | "
                     f"{t.messages:>9} msgs | "
                     + (f"{rate:.1f} Hz" if rate is not None else "- Hz") + size)
    config = configuration(info)
    lines.append("Configuration:" + ("" if config else " none in the file's metadata"))
    for node, values in config.items():
        lines.append(f"  {node}: " + ", ".join(f"{k} {v}" for k, v in values.items()))
    return "\n".join(lines)
