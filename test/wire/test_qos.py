"""QoS conversion: live profile -> plain -> rosbag2 metadata -> plain -> live profile."""

from __future__ import annotations

import yaml
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from nhsmc_ros.wire.qos import (INFINITE_NS, matching_profile, metadata_yaml, plain_profile,
                                profiles_from_metadata)


def test_zero_durations_are_written_as_unset():
    """rclpy reports an unset duration as 0 on some middlewares: written as rmw's infinite
    (it raised TypeError inside the recorder's discovery timer)."""
    live = QoSProfile(depth=5, deadline=Duration(nanoseconds=0),
                      lifespan=Duration(nanoseconds=0))
    plain = plain_profile(live)
    assert plain["deadline_ns"] is None and plain["lifespan_ns"] is None
    entry = yaml.safe_load(metadata_yaml([plain]))[0]
    assert entry["deadline"] == {"sec": INFINITE_NS // 10**9, "nsec": INFINITE_NS % 10**9}
    assert entry["lifespan"] == entry["deadline"] == entry["liveliness_lease_duration"]
    assert yaml.safe_load(metadata_yaml([{"deadline_ns": None, "lifespan_ns": 0}]))


def test_a_set_duration_and_the_policies_survive_the_round_trip():
    live = QoSProfile(depth=3, reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL,
                      lifespan=Duration(seconds=2, nanoseconds=5))
    back = profiles_from_metadata(metadata_yaml([plain_profile(live)]))
    assert back == [{"history": "keep_last", "depth": 3, "reliability": "best_effort",
                     "durability": "transient_local", "liveliness": "system_default",
                     "deadline_ns": None, "lifespan_ns": 2_000_000_005,
                     "liveliness_lease_ns": None}]


class _Garbage:
    history = object()
    depth = -4
    reliability = "sometimes"
    deadline = "soon"
    lifespan = Duration(nanoseconds=-1)


def test_a_malformed_answer_gives_defaults_never_an_exception():
    plain = plain_profile(_Garbage())
    assert plain["reliability"] == "reliable" and plain["depth"] == 10
    assert plain["history"] == "keep_last" and plain["deadline_ns"] is None
    assert plain["lifespan_ns"] is None
    assert yaml.safe_load(metadata_yaml([plain]))


def test_unreadable_metadata_gives_no_profiles():
    for text in ("", "{", "7", "- 3\n- [x]\n"):
        assert profiles_from_metadata(text) == [], text
    bad_fields, = profiles_from_metadata("- {depth: x, deadline: {sec: a}, reliability: 3}")
    assert bad_fields["depth"] == 10 and bad_fields["deadline_ns"] is None
    assert bad_fields["reliability"] == "reliable"


def test_matching_profile_follows_rosbag2s_rule():
    reliable = plain_profile(QoSProfile(depth=1))
    best = plain_profile(QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
    latched = plain_profile(QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    assert matching_profile([reliable, best], 7).reliability == ReliabilityPolicy.BEST_EFFORT
    assert matching_profile([reliable], 7).reliability == ReliabilityPolicy.RELIABLE
    assert matching_profile([latched], 7).durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert matching_profile([latched, reliable], 7).durability == DurabilityPolicy.VOLATILE
    assert matching_profile([], 7).depth == 7
