"""Lockstep simulation: the plant owns time; runs are deterministic and match the offline core."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from rosbag_tools import read_decoded, stamp_ns

DURATION = 3.0


def lockstep_run(tmp_path, env, name, params="config/paper.yaml"):
    from nhsmc_ros.resources import package_file

    out = tmp_path / f"{name}.mcap"
    proc = subprocess.run(
        [sys.executable, "-m", "nhsmc_ros.cli", "demo", "--lockstep", "--duration",
         str(DURATION), "--json", "--out", str(out), "--log-dir", str(tmp_path / name),
         "--params", str(package_file(params))],
        capture_output=True, text=True, timeout=180, env=env)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout), recorded_series(out)


def recorded_series(out) -> dict[str, dict[int, list[float]]]:
    """Per topic, the values of the first message of each stamp."""
    series: dict[str, dict[int, list[float]]] = {"/state": {}, "/wheel_torques": {}}
    newest = -1
    for topic, _, msg in read_decoded(out, ["/state", "/wheel_torques"]):
        stamp = stamp_ns(msg)
        if topic == "/state":
            series[topic].setdefault(stamp, list(msg.position) + list(msg.velocity))
            continue
        # an answer carries the newest state's stamp (a resent state's answer, again); the
        # SMC's zero torque at deactivation is stamped with its clock, the last /clock (2.98
        # s): older. Taken for the answer to 2.98 when the recorder lost that one, it once
        # failed the bit-identity test
        if stamp >= newest:
            newest = stamp
            series[topic].setdefault(stamp, list(msg.effort))
    return series


def lockstep_pair(tmp_path_factory, label, params="config/paper.yaml"):
    """Two lockstep runs "a" and "b" of `params`, each on its own domain: (metrics, series,
    recording, environment) each."""
    from conftest import next_domain_id
    from nhsmc_ros.launcher import ros_environment
    from pathlib import Path

    tmp = tmp_path_factory.mktemp(label)
    runs = []
    for name in ("a", "b"):
        env = ros_environment(log_dir=tmp / name / "ros", domain_id=next_domain_id())
        env["PYTHONPATH"] = str(Path(__file__).resolve().parents[2])
        runs.append((*lockstep_run(tmp, env, name, params), tmp / f"{name}.mcap", env))
    return runs


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    return [(metrics, series) for metrics, series, *_ in lockstep_pair(tmp_path_factory,
                                                                       "lockstep")]


def recorded(series, topic, steps=int(DURATION * 1000)):
    """(k, values) of the samples k = 0..steps-1 the recording holds: the recorder's
    subscription to a best-effort stream may lose a few under load (a fresh-clone run lost 31);
    at least 95 % must be there."""
    got = [(k, series[topic][k * 1_000_000]) for k in range(steps)
           if k * 1_000_000 in series[topic]]
    assert len(got) >= 0.95 * steps, f"{topic}: {len(got)} of {steps} samples recorded"
    return [k for k, _ in got], np.array([v for _, v in got])


def test_two_lockstep_runs_are_bit_identical(two_runs):
    (ma, a), (mb, b) = two_runs
    for topic in ("/state", "/wheel_torques"):
        recorded(a, topic), recorded(b, topic)
        common = sorted(a[topic].keys() & b[topic].keys())
        assert len(common) >= 0.9 * DURATION * 1000
        assert [a[topic][k] for k in common] == [b[topic][k] for k in common], \
            f"{topic} differs between two lockstep runs"
    assert ma["reaching_time_s"] == mb["reaching_time_s"] <= 0.3
    print(f"lockstep wall time for {DURATION} s simulated: {ma['wall_s']:.2f} s, "
          f"{mb['wall_s']:.2f} s")


def test_lockstep_matches_offline_simulation(two_runs):
    assert_matches_offline(two_runs[0][1], "config/paper.yaml")


def test_the_analysis_of_a_lockstep_recording_gives_the_offline_metrics(two_runs):
    """Samples equal to the offline run give its metrics; control energy checked against the
    sum of tau^2 dt over the offline torques (held until the next sample)."""
    from nhsmc_ros.core.config import scenario_from_params
    from nhsmc_ros.core.param_files import load_params_file
    from nhsmc_ros.resources import package_file

    offline = scenario_from_params({**load_params_file(package_file("config/paper.yaml")),
                                    "simulation.duration": DURATION}).simulate()
    expected = offline.metrics()
    energy = (offline.tau[:-1] ** 2 * np.diff(offline.t_tau)[:, None]).sum(axis=0)
    assert np.allclose(list(expected["control_energy"].values()), energy, rtol=1e-12)
    got = two_runs[0][0]
    assert got["damage"] is None and got["loop"]["interruptions"] == 0, got
    assert got["samples"] == expected["samples"] == DURATION * 1000 + 1
    assert got["reaching_time_s"] == pytest.approx(expected["reaching_time_s"], abs=1e-12)
    for name in ("max_abs_tau", "control_energy", "chattering_tv_per_s", "rms_e",
                 "max_abs_e_after_settle", "max_abs_edot_after_settle"):
        assert got[name].keys() == expected[name].keys(), name
        for key, value in expected[name].items():
            assert got[name][key] == pytest.approx(value, rel=1e-9, abs=1e-12), (name, key)


def test_a_planar_lockstep_run_matches_offline_and_plots_its_path(tmp_path, ros_env):
    """The look-ahead output through the nodes (z_d windows of [x, y], the general law)
    equals the offline run; `nhsmc analyze` gives its planar metrics and the top-down view."""
    params = "config/wmr_figure8.yaml"
    metrics, series = lockstep_run(tmp_path, ros_env, "planar", params)
    assert_matches_offline(series, params)
    assert metrics["configuration"] == "recording (/smc_node)"
    assert metrics["max_cross_track_after_settle"] < 0.01, metrics
    svg = tmp_path / "planar.svg"
    proc = subprocess.run(
        [sys.executable, "-m", "nhsmc_ros.cli", "analyze", str(tmp_path / "planar.mcap"),
         "--json", "--plot", str(svg)], capture_output=True, text=True, timeout=120,
        env=ros_env)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["max_cross_track_after_settle"] == metrics[
        "max_cross_track_after_settle"]
    text = svg.read_text()
    for label in ("Top-down view (odom frame)", "reference path z_d", "look-ahead point z",
                  "Position error of x", "pose every 1 s"):
        assert label in text, label


def test_a_recorder_held_up_for_a_second_loses_nothing_of_a_lockstep_run(tmp_path, ros_env):
    """The recorder stopped (SIGSTOP) for 1 s once the run steps, as a loaded machine may hold
    it up: the lockstep streams are reliable with a deep history, their writers wait for its
    acknowledgement when they stop and it records its backlog before it ends, so every sample
    is recorded and the recording's metrics are simulate's (with best-effort streams it lost
    a third of the states of an 8 s run, and its metrics with them)."""
    import signal
    import time

    out, logs = tmp_path / "held.mcap", tmp_path / "held"
    demo = subprocess.Popen(
        [sys.executable, "-m", "nhsmc_ros.cli", "demo", "--lockstep", "--duration",
         str(DURATION), "--json", "--out", str(out), "--log-dir", str(logs)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ros_env)
    try:
        deadline = time.monotonic() + 120
        plant_log = logs / "plant_node.log"
        while not (plant_log.exists() and "first torque received" in plant_log.read_text()):
            assert demo.poll() is None and time.monotonic() < deadline, demo.stderr.read()
            time.sleep(0.01)
        pids = subprocess.run(["pgrep", "-P", str(demo.pid), "-f", "nhsmc_ros.nodes.recorder"],
                              capture_output=True, text=True).stdout.split()
        assert len(pids) == 1, pids
        os.kill(int(pids[0]), signal.SIGSTOP)
        time.sleep(1.0)
        os.kill(int(pids[0]), signal.SIGCONT)
        stdout, stderr = demo.communicate(timeout=180)
    finally:
        if demo.poll() is None:
            demo.kill()
    assert demo.returncode == 0, stderr
    series = recorded_series(out)
    assert [len(series[t]) for t in series] == [DURATION * 1000 + 1] * 2
    assert_matches_offline(series, "config/paper.yaml")
    metrics = json.loads(stdout)
    offline = _offline("config/paper.yaml").metrics()
    assert metrics["samples"] == offline["samples"]
    for name in ("rms_e", "max_abs_e_after_settle", "control_energy"):
        for key, value in offline[name].items():
            assert metrics[name][key] == pytest.approx(value, rel=1e-9, abs=1e-12), (name, key)


def _offline(params):
    from nhsmc_ros.core.config import scenario_from_params
    from nhsmc_ros.core.param_files import load_params_file
    from nhsmc_ros.resources import package_file

    return scenario_from_params({**load_params_file(package_file(params)),
                                 "simulation.duration": DURATION}).simulate()


def assert_matches_offline(series, params):
    from nhsmc_ros.core.config import scenario_from_params
    from nhsmc_ros.core.param_files import load_params_file
    from nhsmc_ros.resources import package_file

    offline = scenario_from_params({**load_params_file(package_file(params)),
                                    "simulation.duration": DURATION}).simulate()
    n = offline.q.shape[1]
    k, states = recorded(series, "/state")
    worst_q = max(np.abs(states[:, :n] - offline.q[k]).max(),
                  np.abs(states[:, n:] - offline.qd[k]).max())
    k, torques = recorded(series, "/wheel_torques")
    worst_tau = (np.abs(torques - offline.tau[k]).max(axis=1)
                 / (1.0 + np.abs(offline.tau[k]).max(axis=1))).max()
    assert worst_q < 1e-9, worst_q
    assert worst_tau < 1e-9, worst_tau


def test_a_controller_that_is_gone_ends_the_run_with_an_error_not_a_different_result(group):
    """A late answer is waited for; after lockstep_timeout the controller is gone: the plant
    says so and exits 1 (never a step with a torque nobody computed, never a hang)."""
    import time

    from test_loop import paper_params

    ros = ["--ros-args", "--params-file", paper_params()]
    sim = ["-p", "use_sim_time:=true"]
    plant = group.start_module("plant_node", "nhsmc_ros.nodes.plant_node",
                               [*ros, "-p", "lockstep:=true", "-p", "lockstep_timeout:=1.0"])
    group.start_module("smc_node", "nhsmc_ros.nodes.smc_node", [*ros, *sim])
    group.start_module("recorder", "nhsmc_ros.nodes.recorder",
                       [*ros, *sim, "-p", "topics:=['/state']", "-p",
                        f"output:={group.log_dir / 'x.mcap'}"])
    assert group.wait_ready({"/plant_node": "active", "/smc_node": "active"}).ready
    ref = group.start_module("reference_node", "nhsmc_ros.nodes.reference_node",
                             [*ros, *sim, "-p", "wait_for_subscribers:=1"])
    ready = group.wait_ready({"/reference_node": "active"},
                             modes={"/smc_node": "tracking"})
    assert ready.ready, ready.describe() + plant.log()
    # the SMC's first answer may still be on its way: killed before it arrives, the plant
    # would rightly keep holding (a fresh-clone run killed it that soon)
    assert plant.wait_for_log("first torque received", 10), plant.log()
    group.kill("smc_node")
    t_kill = time.monotonic()
    assert plant.popen.wait(timeout=30) == 1, plant.log()
    assert time.monotonic() - t_kill >= 0.9  # the timeout was waited out
    assert "within 1 s (lockstep_timeout): the controller is gone" in plant.log()
    assert "zero torque" not in plant.log()
    assert ref.returncode is None
    codes = group.stop(["reference_node", "recorder"])
    assert all(c == 0 for c in codes.values()), codes


def test_a_lost_sample_is_sent_again_not_replaced_by_zero_torque(group):
    """The streams are best effort: a state (or its answer) may be lost. The plant sends an
    unanswered state again after lockstep_retry and the step waits for the answer; its last
    /diagnostics says so."""
    from conftest import probe_cmd
    from rosbag_tools import read_decoded
    from test_loop import paper_params

    ros = ["--ros-args", "--params-file", paper_params()]
    out = group.log_dir / "diag.mcap"
    rec = group.start_module("recorder", "nhsmc_ros.nodes.recorder",
                             [*ros, "-p", "topics:=['/diagnostics']", "-p", f"output:={out}"])
    plant = group.start_module("plant_node", "nhsmc_ros.nodes.plant_node",
                               [*ros, "-p", "lockstep:=true", "-p", "lockstep_retry:=0.01",
                                "-p", "stop_after:=0.5"])
    ready = group.wait_ready({"/plant_node": "active"},
                             {"/recorder": ["/diagnostics"]})
    assert ready.ready, ready.describe() + plant.log() + rec.log()
    # 500 steps: the states at 0 .. 0.5 s, 501 answers (the last state's ends the run)
    probe = subprocess.run(probe_cmd("lossy_controller", "25", "501"), capture_output=True,
                           text=True, timeout=120, env=group.env)
    assert probe.returncode == 0, probe.stderr
    ignored = json.loads(probe.stdout)["ignored"]
    assert ignored == 20
    plant.popen.wait(timeout=30)  # done after stop_after: the plant ends by itself
    assert plant.returncode == 0, plant.log()
    plant.stopped = True
    assert group.stop(["recorder"], timeout=10.0) == {"recorder": 0}
    last = [{kv.key: kv.value for kv in s.values} for _, _, m in read_decoded(out)
            for s in m.status if s.name.startswith("plant_node")][-1]
    assert last["role"] == "plant" and last["lifecycle"] == "active"
    assert int(last["steps"]) == 500 and int(last["lockstep_timeouts"]) == 0, last
    assert int(last["lockstep_retries"]) >= ignored, last
