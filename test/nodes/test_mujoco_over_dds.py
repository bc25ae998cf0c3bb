"""plant_node on MuJoCo physics (plant.engine: mujoco) over loopback DDS: lockstep runs are
bit-identical and equal the offline simulation, the slip is published, recorded and analysed,
and the real-time loop tracks the figure-eight within twice the exact plant's error."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from rosbag_tools import read_decoded, stamp_ns
from tracking import metrics_outside_interruptions  # noqa: E402
from test_lockstep import DURATION, assert_matches_offline, lockstep_pair, recorded

pytest.importorskip("mujoco")

PARAMS = "config/mujoco_diffdrive.yaml"


def slip_series(path):
    return {stamp_ns(msg): list(msg.velocity) for _, _, msg in read_decoded(path, ["/slip"])}


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    return [(metrics, series, slip_series(path), path, env) for metrics, series, path, env
            in lockstep_pair(tmp_path_factory, "mujoco_lockstep", PARAMS)]


def test_two_mujoco_lockstep_runs_are_bit_identical(two_runs):
    (_, a, slip_a, *_), (_, b, slip_b, *_) = two_runs
    for topic in ("/state", "/wheel_torques"):
        common = sorted(a[topic].keys() & b[topic].keys())
        assert len(common) >= 0.9 * DURATION * 1000
        assert [a[topic][k] for k in common] == [b[topic][k] for k in common], topic
    common = sorted(slip_a.keys() & slip_b.keys())
    assert len(common) >= 0.9 * DURATION * 1000
    assert [slip_a[k] for k in common] == [slip_b[k] for k in common]


def test_the_mujoco_lockstep_run_equals_the_offline_one(two_runs):
    assert_matches_offline(two_runs[0][1], PARAMS)


def test_the_slip_is_recorded_analysed_and_plotted(two_runs, tmp_path):
    from nhsmc_ros.core.config import scenario_from_params
    from nhsmc_ros.core.param_files import load_params_file
    from nhsmc_ros.resources import package_file

    metrics, series, slip, path, env = two_runs[0]
    offline = scenario_from_params({**load_params_file(package_file(PARAMS)),
                                    "simulation.duration": DURATION}).simulate()
    k, _ = recorded(series, "/state")
    got = np.array([slip[i * 1_000_000] for i in k if i * 1_000_000 in slip])
    assert len(got) >= 0.95 * len(k)
    assert np.abs(got - offline.slip[[i for i in k if i * 1_000_000 in slip]]).max() < 1e-9
    svg, csv_dir = tmp_path / "run.svg", tmp_path / "csv"
    proc = subprocess.run(
        [sys.executable, "-m", "nhsmc_ros.cli", "analyze", str(path), "--json", "--plot",
         str(svg), "--csv", str(csv_dir)], capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 0, proc.stderr
    analysed = json.loads(proc.stdout)
    assert analysed["slip"] == metrics["slip"]
    assert set(analysed["slip"]["max_abs"]) == {"lateral", "wheel_right", "wheel_left"}
    assert analysed["slip"]["max_abs"]["wheel_right"] == pytest.approx(
        np.abs(offline.slip[:, 1]).max(), rel=1e-6)
    assert "Slip (MuJoCo plant)" in svg.read_text()
    header = next(p for p in csv_dir.iterdir() if "tracking" in p.name).read_text().split("\n")[0]
    assert header.endswith("slip_lateral,slip_wheel_right,slip_wheel_left"), header
    diags = [msg for _, _, msg in read_decoded(path, ["/diagnostics"])]
    keys = {v.key for msg in diags for s in msg.status if "plant" in s.name for v in s.values}
    assert {"slip_peak.lateral", "slip_peak.wheel_right", "slip_peak.wheel_left"} <= keys


def test_the_real_time_loop_on_mujoco_tracks_within_twice_the_exact_plants_error(tmp_path,
                                                                                 ros_env):
    from nhsmc_ros.core.config import scenario_from_params
    from nhsmc_ros.core.param_files import load_params_file
    from nhsmc_ros.resources import package_file

    exact = scenario_from_params({**load_params_file(package_file(PARAMS)),
                                  "plant.engine": "exact", "simulation.duration": 4.0})
    bound = 2.0 * exact.metrics(exact.simulate())["max_cross_track_after_settle"]
    proc = subprocess.run(
        [sys.executable, "-m", "nhsmc_ros.cli", "demo", "--duration", "4", "--json",
         "--params", str(package_file(PARAMS)), "--out", str(tmp_path / "rt.mcap"),
         "--log-dir", str(tmp_path / "logs")],
        capture_output=True, text=True, timeout=180, env=ros_env)
    assert proc.returncode == 0, proc.stderr
    m = json.loads(proc.stdout)
    print(f"MuJoCo real time: max cross-track after 1 s {m['max_cross_track_after_settle']:.4f} "
          f"m (2x exact offline: {bound:.4f}), slip after settle "
          f"{m['slip']['max_abs_after_settle']}, interruptions {m['loop']['interruptions']}")
    assert m["slip"]["samples"] > 1000  # recorded throughout (a loaded recorder loses a few)
    if m["loop"]["interruptions"]:
        assert "interrupted" in proc.stderr, proc.stderr
    tracked = metrics_outside_interruptions(str(tmp_path / "rt.mcap"))
    assert tracked["max_cross_track_after_settle"] <= bound, (tracked, m["loop"])
    assert max(tracked["slip"]["max_abs_after_settle"].values()) < 0.05


@pytest.mark.parametrize("max_torque,said", [
    (1.0e300, "the plant stopped: MuJoCo became unstable at t = 0.3"),
    (1.0e6, "the torque answering the state at 0.334 s is refused (|tau| > max_torque 1e+06)"),
])
def test_an_unstable_mujoco_plant_stops_says_why_and_fails_the_lockstep_run(
        tmp_path, ros_env, max_torque, said):
    """The paper's torques on mu = 1 without a limit: MuJoCo's accelerations blow up at
    0.34 s. The plant stops (it would otherwise be reset to its start without a word), says
    why in its log and as ERROR on /diagnostics, and the lockstep run fails. With the plant's
    default max_torque the torques are refused first (1.8e6 N m at 0.334 s): a lockstep run
    ends there, at once, saying so (it used to step on with zero torque)."""
    params = tmp_path / "unstable.yaml"
    params.write_text("\n".join(
        f"/**/{node}:\n  ros__parameters:\n    system: {{type: wmr}}"
        + (f"\n    plant: {{engine: mujoco}}\n    max_torque: {max_torque:e}"
           if node == "plant_node" else "")
        for node in ("plant_node", "smc_node", "reference_node")) + "\n")
    out, logs = tmp_path / "unstable.mcap", tmp_path / "logs"
    proc = subprocess.run(
        [sys.executable, "-m", "nhsmc_ros.cli", "demo", "--lockstep", "--duration", "2",
         "--params", str(params), "--out", str(out), "--log-dir", str(logs)],
        capture_output=True, text=True, timeout=180, env=ros_env)
    assert proc.returncode == 1, proc.stderr
    assert "node(s) failed: plant_node (exit 1)" in proc.stderr
    log = (logs / "plant_node.log").read_text()
    assert said in log, log[-3000:]
    assert "lockstep_timeout" not in log  # said at once, not after waiting the timeout out
    errors = [s for _, _, msg in read_decoded(out, ["/diagnostics"]) for s in msg.status
              if any(v.key == "plant_failed" for v in s.values)]
    assert errors and errors[-1].level == 2
    assert said.split(": ")[-1][:40] in errors[-1].message, errors[-1].message
