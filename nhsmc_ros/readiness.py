"""Readiness from ROS itself: `python -m nhsmc_ros.readiness` waits until managed nodes are in
a lifecycle state (their `get_state` service), nodes have subscribed topics (the ROS graph)
and nodes say a mode in their /diagnostics status, then prints one JSON object and exits 0 (1
when the timeout passes first; the JSON says what is missing). It runs as its own process so
that a DDS participant never lives in the caller (the CLI, pytest), whose teardown could hang.

    python -m nhsmc_ros.readiness --state /plant_node=active --state /smc_node=active \\
        --subscribed /recorder=/state,/wheel_torques --timeout 30
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import Any

LIFECYCLE_IDS = {"unconfigured": 1, "inactive": 2, "active": 3, "finalized": 4}


def _split(node: str) -> tuple[str, str]:
    """(namespace, name) of a fully qualified node name."""
    ns, _, name = node.rpartition("/")
    return ns or "/", name


def wait(states: dict[str, str], subscribed: dict[str, list[str]], timeout: float,
         modes: dict[str, str] | None = None, exists: list[str] | None = None
         ) -> dict[str, Any]:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from lifecycle_msgs.srv import GetState

    from .core.diagnostic_keys import MODE

    rclpy.init(args=[], domain_id=int(os.environ.get("ROS_DOMAIN_ID", "0") or 0))
    node = rclpy.create_node(f"nhsmc_readiness_{os.getpid()}")
    clients = {n: node.create_client(GetState, f"{n}/get_state") for n in states}
    pending: dict[str, Any] = {}
    seen: dict[str, str] = {}
    missing_subs = {n: set(t) for n, t in subscribed.items()}
    absent = set(exists or [])
    modes = dict(modes or {})
    said: dict[str, str] = {}

    def on_status(msg: Any) -> None:
        for status in msg.status:
            if status.hardware_id in modes:
                values = {kv.key: kv.value for kv in status.values}
                if MODE in values:
                    said[status.hardware_id] = values[MODE]

    if modes:  # the nodes say a mode change on /diagnostics at once
        node.create_subscription(DiagnosticArray, "/diagnostics", on_status, 50)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for name, client in clients.items():
            if seen.get(name) == states[name]:
                continue
            future = pending.get(name)
            if future is None and client.service_is_ready():
                pending[name] = client.call_async(GetState.Request())
            elif future is not None and future.done():
                pending.pop(name)
                result = future.result()
                if result is not None:
                    seen[name] = result.current_state.label
        for sub_node, topics in missing_subs.items():
            ns, name = _split(sub_node)
            for topic in list(topics):
                if any(i.node_name == name and i.node_namespace == ns
                       for i in node.get_subscriptions_info_by_topic(topic)):
                    topics.discard(topic)
        if absent:
            absent -= {f"{ns.rstrip('/')}/{name}" for name, ns in
                       node.get_node_names_and_namespaces()}
        done = not absent and all(seen.get(n) == s for n, s in states.items()) and not any(
            missing_subs.values()) and all(said.get(n) == m for n, m in modes.items())
        if done:
            break
        rclpy.spin_once(node, timeout_sec=0.05)
    _leave(node)
    missing = [f"{n} is {seen.get(n, 'not answering get_state')}, not {s}"
               for n, s in states.items() if seen.get(n) != s]
    missing += [f"{n} is not in the ROS graph" for n in sorted(absent)]
    missing += [f"{n} has not subscribed {t}" for n, ts in missing_subs.items()
                for t in sorted(ts)]
    missing += [f"{n} says mode {said.get(n, '(nothing)')}, not {m}" for n, m in modes.items()
                if said.get(n) != m]
    return {"ready": not missing, "states": seen, "modes": said, "missing": missing}


def _leave(node: Any) -> None:
    """A clean DDS teardown (a participant that vanishes without one makes the nodes' service
    replies to the next readiness check seconds late), bounded: Fast DDS can hang in it."""
    import threading

    import rclpy

    timer = threading.Timer(3.0, os._exit, (3,))
    timer.daemon = True
    timer.start()
    node.destroy_node()
    rclpy.shutdown()
    timer.cancel()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m nhsmc_ros.readiness")
    parser.add_argument("--state", action="append", default=[], metavar="NODE=STATE")
    parser.add_argument("--subscribed", action="append", default=[], metavar="NODE=T1,T2")
    parser.add_argument("--mode", action="append", default=[], metavar="NODE=MODE",
                        help="the mode the node's /diagnostics status says (smc_node: "
                        "tracking)")
    parser.add_argument("--exists", action="append", default=[], metavar="NODE")
    parser.add_argument("--timeout", type=float, default=30.0)
    args = parser.parse_args(argv)
    states = dict(item.split("=", 1) for item in args.state)
    subscribed = {n: t.split(",") for n, t in (item.split("=", 1) for item in args.subscribed)}
    modes = dict(item.split("=", 1) for item in args.mode)
    result = wait(states, subscribed, args.timeout, modes, args.exists)
    print(json.dumps(result), flush=True)
    return 0 if result["ready"] else 1


if __name__ == "__main__":
    sys.exit(main())
