"""Readiness from ROS itself: `python -m nhsmc_ros.readiness` waits until managed nodes are in
a lifecycle state (their `get_state` service), nodes have subscribed topics (the ROS graph),
nodes say a mode in their /diagnostics status, a number in their status has reached a value
(the plant's `steps`: it has simulated that many periods) and nodes are in the graph, then
prints one JSON object and exits 0 (1 when the timeout passes first; the JSON says what is
missing). With `--serve` it answers one such request per line of stdin (JSON) with one line
of JSON, so that a process group keeps one participant whose view of the graph is already
complete.

It runs as its own process so that a DDS participant never lives in the caller (the CLI,
pytest), whose teardown could hang.

    python -m nhsmc_ros.readiness --state /plant_node=active --state /smc_node=active \\
        --subscribed /recorder=/state,/wheel_torques --mode /smc_node=tracking \
        --reached /plant_node=steps:2000 --timeout 30
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import Any, cast

RETRY_S = 1.0
"""A get_state request unanswered this long is sent again (a restarted node's new server)."""


def _split(node: str) -> tuple[str, str]:
    """(namespace, name) of a fully qualified node name."""
    ns, _, name = node.rpartition("/")
    return ns or "/", name


class Checker:
    """One participant that answers readiness requests."""

    def __init__(self) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray

        rclpy.init(args=[], domain_id=int(os.environ.get("ROS_DOMAIN_ID", "0") or 0))
        self.node = rclpy.create_node(f"nhsmc_readiness_{os.getpid()}")
        self._clients: dict[str, Any] = {}
        self._said: dict[str, tuple[str, int]] = {}
        """hardware_id -> (mode, the status's source timestamp in ns, this host's clock)"""
        self._numbers: dict[str, dict[str, float]] = {}
        """hardware_id -> the numbers of its last status"""
        # two parameters: rclpy passes the message info too (typed as one in its stubs)
        self.node.create_subscription(DiagnosticArray, "/diagnostics",
                                      cast(Any, self._on_status), 100)

    def _on_status(self, msg: Any, info: Any) -> None:
        from .core.diagnostic_keys import MODE

        sent = int(info["source_timestamp"])
        for status in msg.status:
            numbers = self._numbers.setdefault(status.hardware_id, {})
            for kv in status.values:
                if kv.key == MODE:
                    self._said[status.hardware_id] = (kv.value, sent)
                try:
                    numbers[kv.key] = float(kv.value)
                except ValueError:
                    pass

    def _short_of(self, reached: dict[str, dict[str, float]]) -> list[str]:
        """What `reached` asks that the nodes' last statuses do not say yet."""
        short = []
        for node, wanted in reached.items():
            numbers = self._numbers.get(node, {})
            for key, least in wanted.items():
                now = numbers.get(key)
                if now is None or now < least:
                    said = "(nothing yet)" if now is None else f"{now:g}"
                    short.append(f"{node} says {key} {said}, not yet {least:g}")
        return short

    def _fresh_mode(self, node: str, since_ns: int) -> str | None:
        """The mode `node` said in a status sent after `since_ns` (statuses queued while no
        request ran are older: not an answer to this one)."""
        mode, sent = self._said.get(node, (None, 0))
        return mode if sent >= since_ns else None

    def _spin(self, timeout: float) -> None:
        import rclpy

        rclpy.spin_once(self.node, timeout_sec=timeout)

    def _client(self, name: str) -> Any:
        from lifecycle_msgs.srv import GetState

        if name not in self._clients:
            self._clients[name] = self.node.create_client(GetState, f"{name}/get_state")
        return self._clients[name]

    def wait(self, states: dict[str, str], subscribed: dict[str, list[str]], timeout: float,
             modes: dict[str, str] | None = None, exists: list[str] | None = None,
             reached: dict[str, dict[str, float]] | None = None) -> dict[str, Any]:
        from lifecycle_msgs.srv import GetState

        modes = dict(modes or {})
        reached = {n: {k: float(v) for k, v in kv.items()} for n, kv in (reached or {}).items()}
        since = time.time_ns()
        pending: dict[str, tuple[Any, float]] = {}
        seen: dict[str, str] = {}
        missing_subs = {n: set(t) for n, t in subscribed.items()}
        absent = set(exists or [])
        deadline = time.monotonic() + timeout
        while True:
            now = time.monotonic()
            for name, state in states.items():
                if seen.get(name) == state:
                    continue
                client = self._client(name)
                future, sent = pending.get(name, (None, 0.0))
                if future is not None and future.done():
                    pending.pop(name)
                    result = future.result()
                    if result is not None:
                        seen[name] = result.current_state.label
                    future = None
                if (future is None or now - sent > RETRY_S) and client.service_is_ready():
                    pending[name] = (client.call_async(GetState.Request()), now)
            for sub_node, topics in missing_subs.items():
                ns, name = _split(sub_node)
                for topic in list(topics):
                    if any(i.node_name == name and i.node_namespace == ns
                           for i in self.node.get_subscriptions_info_by_topic(topic)):
                        topics.discard(topic)
            if absent:
                absent -= {f"{ns.rstrip('/')}/{name}" for name, ns in
                           self.node.get_node_names_and_namespaces()}
            done = (not absent and all(seen.get(n) == s for n, s in states.items())
                    and not any(missing_subs.values())
                    and all(self._fresh_mode(n, since) == m for n, m in modes.items())
                    and not self._short_of(reached))
            if done or time.monotonic() >= deadline:
                break
            self._spin(0.02)
        missing = [f"{n} is not in the ROS graph" for n in sorted(absent)]
        missing += [f"{n} is {seen.get(n, 'not answering get_state')}, not {s}"
                    for n, s in states.items() if seen.get(n) != s]
        missing += [f"{n} has not subscribed {t}" for n, ts in missing_subs.items()
                    for t in sorted(ts)]
        said = {n: self._fresh_mode(n, since) for n in modes}
        missing += [f"{n} says mode {said[n] or '(nothing yet)'}, not {m}"
                    for n, m in modes.items() if said[n] != m]
        missing += self._short_of(reached)
        return {"ready": not missing, "states": seen, "modes": said, "missing": missing}

    def close(self) -> None:
        """A clean DDS teardown (a participant that vanishes without one makes the nodes'
        service replies to the next readiness check seconds late), bounded: Fast DDS can hang
        in it."""
        import threading

        import rclpy

        timer = threading.Timer(3.0, os._exit, (3,))
        timer.daemon = True
        timer.start()
        self.node.destroy_node()
        rclpy.shutdown()
        timer.cancel()


def request(states: dict[str, str] | None = None, subscribed: dict[str, list[str]] | None = None,
            modes: dict[str, str] | None = None, exists: list[str] | None = None,
            timeout: float = 30.0, reached: dict[str, dict[str, float]] | None = None
            ) -> dict[str, Any]:
    """One request in the form `--serve` reads."""
    return {"states": states or {}, "subscribed": subscribed or {}, "modes": modes or {},
            "exists": list(exists or []), "timeout": timeout, "reached": reached or {}}


def _answer(checker: Checker, req: dict[str, Any]) -> dict[str, Any]:
    return checker.wait(dict(req.get("states", {})), dict(req.get("subscribed", {})),
                        float(req.get("timeout", 30.0)), dict(req.get("modes", {})),
                        list(req.get("exists", [])), dict(req.get("reached", {})))


def _reached(items: list[str]) -> dict[str, dict[str, float]]:
    """`--reached NODE=KEY:VALUE` arguments as a request's `reached`."""
    out: dict[str, dict[str, float]] = {}
    for item in items:
        node, _, kv = item.partition("=")
        key, _, value = kv.rpartition(":")
        out.setdefault(node, {})[key] = float(value)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m nhsmc_ros.readiness")
    parser.add_argument("--state", action="append", default=[], metavar="NODE=STATE")
    parser.add_argument("--subscribed", action="append", default=[], metavar="NODE=T1,T2")
    parser.add_argument("--mode", action="append", default=[], metavar="NODE=MODE",
                        help="the mode the node's /diagnostics status says (smc_node: "
                        "tracking)")
    parser.add_argument("--reached", action="append", default=[], metavar="NODE=KEY:VALUE",
                        help="a number the node's /diagnostics status says has reached VALUE "
                        "(plant_node: steps)")
    parser.add_argument("--exists", action="append", default=[], metavar="NODE")
    parser.add_argument("--timeout", type=float, default=30.0)
    parser.add_argument("--serve", action="store_true",
                        help="answer one JSON request per line of stdin until it closes")
    args = parser.parse_args(argv)
    import signal

    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))  # stopped mid-wait: a clean leave
    checker = Checker()
    try:
        if args.serve:
            print(json.dumps({"serving": True}), flush=True)
            for line in sys.stdin:
                if line.strip():
                    print(json.dumps(_answer(checker, json.loads(line))), flush=True)
            return 0
        result = _answer(checker, request(
            dict(item.split("=", 1) for item in args.state),
            {n: t.split(",") for n, t in (item.split("=", 1) for item in args.subscribed)},
            dict(item.split("=", 1) for item in args.mode), args.exists, args.timeout,
            _reached(args.reached)))
        print(json.dumps(result), flush=True)
        return 0 if result["ready"] else 1
    finally:
        checker.close()


if __name__ == "__main__":
    sys.exit(main())
