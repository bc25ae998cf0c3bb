"""Real-time runs judged on a shared machine: a check that fails on a run the host disturbed
says nothing of the loop, so the run is made again (a bounded number of times)."""

from __future__ import annotations

import numpy as np

from rosbag_tools import read_decoded, stamp_ns


def disturbed(path, gap_ns=5_000_000, states="/state"):
    """Whether the host held the loop up (a gap of more than 5 periods in the states or the
    torques answering them) somewhere in the recording at `path`."""
    from nhsmc_ros.analysis import interruptions

    t = np.sort([stamp_ns(m) for _, _, m in read_decoded(path, [states])])
    torques = np.sort([stamp_ns(m) for _, _, m in read_decoded(path, ["/wheel_torques"])])
    return bool(interruptions([t, torques], gap_ns * 1e-9))


def on_a_calm_run(tmp_path, name, run, check, attempts=3, states="/state"):
    """`run(path)` records a real-time run, `check(path, result)` judges it. A check that fails
    on a run the host disturbed says nothing of the loop (a CI host once left 38 % of a run
    undisturbed, and a hiccup's push outlasted its recovery margin): the run is made again, up
    to `attempts` times; a failure on an undisturbed run, or on the last, fails the test."""
    for attempt in range(1, attempts + 1):
        path = tmp_path / f"{name}{attempt}.mcap"
        result = run(path)
        try:
            return check(path, result)
        except AssertionError as exc:
            if attempt == attempts or not disturbed(path, states=states):
                raise
            print(f"run {attempt} of {attempts} was disturbed by the host and failed ({exc}); "
                  "again")
