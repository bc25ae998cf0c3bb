"""The resolved configuration of a node as it travels and is stored: a std_msgs/String on the
latched `configuration` topic (one per managed node), and the `nhsmc_ros.configuration` MCAP
metadata record the recorder writes from them (node name -> the same text)."""

from __future__ import annotations

import json
from typing import Any, Mapping

CONFIGURATION_TOPIC = "configuration"
METADATA_NAME = "nhsmc_ros.configuration"
TYPE_NAME = "std_msgs/msg/String"


def configuration_text(node: str, role: str, values: Mapping[str, Any]) -> str:
    return json.dumps({"node": node, "role": role, "parameters": dict(values)},
                      sort_keys=True)


def parse_configuration(text: str) -> dict[str, Any] | None:
    """{node, role, parameters}, or None for text that is not a configuration."""
    try:
        data = json.loads(text)
    except (ValueError, TypeError):
        return None
    if not (isinstance(data, dict) and isinstance(data.get("parameters"), dict)
            and isinstance(data.get("node"), str)):
        return None
    return data


def decode_string(data: bytes) -> str | None:
    """The text of a CDR std_msgs/String, or None."""
    from .cdr import CdrError, CdrReader

    try:
        return CdrReader(data).string()
    except (CdrError, UnicodeDecodeError, ValueError):
        return None
