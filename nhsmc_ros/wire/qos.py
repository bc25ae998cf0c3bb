"""QoS in both directions: a live rclpy profile <-> the plain form <-> rosbag2's
`offered_qos_profiles` metadata (Jazzy layout). rclpy is imported only by the functions that
build or read a live profile, so storage and analysis work without ROS.

The plain form is a dict with history, depth, reliability, durability, liveliness (lower-case
names) and deadline_ns, lifespan_ns, liveliness_lease_ns (None: not set, i.e. infinite)."""

from __future__ import annotations

from typing import Any, Iterable, Mapping

INFINITE_NS = 9223372036854775807
"""rmw's RMW_DURATION_INFINITE, as rosbag2 writes an unset duration."""

DURATIONS = ("deadline_ns", "lifespan_ns", "liveliness_lease_ns")
POLICIES = {"history": ("keep_last", "keep_all", "system_default", "unknown"),
            "reliability": ("reliable", "best_effort", "system_default", "unknown"),
            "durability": ("volatile", "transient_local", "system_default", "unknown"),
            "liveliness": ("automatic", "manual_by_topic", "system_default", "unknown")}
"""rmw's names; a publisher's offered profile reports history as unknown (depth 0)."""
DEFAULTS = {"history": "keep_last", "reliability": "reliable", "durability": "volatile",
            "liveliness": "automatic"}


def _name(value: Any) -> str:
    return str(getattr(value, "name", value)).lower()


def _duration_ns(value: Any) -> int | None:
    """ns of a set duration; None for unset (0, infinite, or not a duration)."""
    ns = getattr(value, "nanoseconds", value)
    if isinstance(ns, bool) or not isinstance(ns, int) or ns <= 0 or ns >= INFINITE_NS:
        return None
    return ns


def plain_profile(profile: Any) -> dict[str, Any]:
    """The plain form of a live profile (an rclpy QoSProfile, e.g. from
    get_publishers_info_by_topic); a policy or duration it cannot read is left at its
    default, so a malformed answer never raises."""
    out: dict[str, Any] = {}
    for key, choices in POLICIES.items():
        name = _name(getattr(profile, key, DEFAULTS[key]))
        out[key] = name if name in choices else DEFAULTS[key]
    depth = getattr(profile, "depth", 10)
    out["depth"] = depth if isinstance(depth, int) and not isinstance(depth, bool) and \
        0 <= depth < 2**31 else 10
    for key, attr in zip(DURATIONS, ("deadline", "lifespan", "liveliness_lease_duration")):
        out[key] = _duration_ns(getattr(profile, attr, None))
    return out


def _duration(ns: Any) -> dict[str, int]:
    sec, nsec = divmod(_duration_ns(ns) or INFINITE_NS, 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def metadata_yaml(profiles: Iterable[Mapping[str, Any]]) -> str:
    """`offered_qos_profiles` metadata from plain profiles (an unset duration is written as
    rmw's infinite)."""
    import yaml

    entries = []
    for p in profiles:
        entry: dict[str, Any] = {
            "history": p.get("history") or DEFAULTS["history"],
            "depth": int(p.get("depth") or 0),
            "reliability": p.get("reliability") or DEFAULTS["reliability"],
            "durability": p.get("durability") or DEFAULTS["durability"],
            "deadline": _duration(p.get("deadline_ns")),
            "lifespan": _duration(p.get("lifespan_ns")),
            "liveliness": p.get("liveliness") or DEFAULTS["liveliness"],
            "liveliness_lease_duration": _duration(p.get("liveliness_lease_ns")),
            "avoid_ros_namespace_conventions": bool(p.get("avoid_ros_namespace_conventions",
                                                          False)),
        }
        entries.append(entry)
    return yaml.safe_dump(entries, sort_keys=False)


def profiles_from_metadata(text: str) -> list[dict[str, Any]]:
    """Plain profiles of `offered_qos_profiles` metadata; [] for text that is not that."""
    import yaml

    try:
        data = yaml.safe_load(text or "") or []
    except yaml.YAMLError:
        return []
    if not isinstance(data, list):
        return []
    out = []
    for entry in data:
        if not isinstance(entry, Mapping):
            continue
        p: dict[str, Any] = {}
        for key, choices in POLICIES.items():
            name = str(entry.get(key, DEFAULTS[key])).lower()
            p[key] = name if name in choices else DEFAULTS[key]
        depth = entry.get("depth", 10)
        p["depth"] = depth if isinstance(depth, int) and not isinstance(depth, bool) else 10
        for key, field in zip(DURATIONS, ("deadline", "lifespan", "liveliness_lease_duration")):
            d = entry.get(field)
            ns = None
            if isinstance(d, Mapping):
                try:
                    ns = int(d.get("sec", 0)) * 1_000_000_000 + int(d.get("nsec", 0))
                except (TypeError, ValueError):
                    ns = None
            p[key] = _duration_ns(ns)
        out.append(p)
    return out


def matching_profile(offered: Iterable[Mapping[str, Any]], depth: int) -> Any:
    """An rclpy QoSProfile that matches every offered profile and gets what each delivers:
    reliable only if all offer reliable, transient-local only if all do (rosbag2's rule for
    the recorder, and the player's for republishing)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    offered = list(offered)
    reliable = all(p.get("reliability", "reliable") == "reliable" for p in offered)
    latched = bool(offered) and all(p.get("durability") == "transient_local" for p in offered)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if reliable
                      else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                      else DurabilityPolicy.VOLATILE)
