"""Each law of controller.law (and the adaptive bound) in smc_node over loopback DDS: the
real-time demo tracks, and smc_state carries the law's integral states; the lockstep run of
the super-twisting law equals the offline simulation to 1e-9."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from calm_runs import on_a_calm_run
import yaml

from rosbag_tools import read_decoded
from tracking import metrics_outside_interruptions  # noqa: E402
from test_lockstep import DURATION, assert_matches_offline, lockstep_run, recorded

LAWS = {  # law, its integral states, a bound on the cross-track error after 1 s that says it
    # tracks (untracked: ~0.5 m); offline they give 0.0085, 0.017, 0.10 and 0.03 m there
    "super_twisting": ({"law": "super_twisting"}, ("v/1", "v/2"), 0.03),
    "adaptive": ({"smc": {"eta_mode": "adaptive"}}, tuple(f"beta_hat/{i}" for i in range(1, 5)),
                 0.05),
    "pid": ({"law": "pid"}, ("i_term/1", "i_term/2"), 0.3),
    "computed_torque": ({"law": "computed_torque"}, (), 0.1),
}


def params_with(tmp_path, controller: dict) -> str:
    """config/wmr_figure8.yaml (the look-ahead point: regular for every law) with `controller`
    set in smc_node's section."""
    from nhsmc_ros.resources import package_file

    data = yaml.safe_load(package_file("config/wmr_figure8.yaml").read_text())
    section = data["/**/smc_node"]["ros__parameters"]["controller"]
    for key, value in controller.items():  # a law's group merged into the file's
        if isinstance(value, dict):
            section.setdefault(key, {}).update(value)
        else:
            section[key] = value
    path = tmp_path / "law.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


@pytest.mark.parametrize("name", list(LAWS))
def test_each_law_runs_in_smc_node(name, tmp_path, ros_env):
    from nhsmc_ros.nodes.smc_node import sliding_layout

    controller, internal, bound = LAWS[name]

    def run(out):
        proc = subprocess.run(
            [sys.executable, "-m", "nhsmc_ros.cli", "demo", "--duration", "3", "--json",
             "--params", params_with(tmp_path, controller), "--out", str(out),
             "--log-dir", str(tmp_path / "logs")],
            capture_output=True, text=True, timeout=120, env=ros_env)
        assert proc.returncode == 0, proc.stderr
        return proc

    def check(out, proc):
        m = json.loads(proc.stdout)
        print(f"{name}: max cross-track after 1 s {m['max_cross_track_after_settle']:.4f} m "
              f"(bound {bound}), interruptions {m['loop']['interruptions']}")
        if m["loop"]["interruptions"]:
            assert "interrupted" in proc.stderr, proc.stderr
        tracked = metrics_outside_interruptions(str(out))
        assert tracked["max_cross_track_after_settle"] < bound, (tracked, m["loop"])
        smc_state = [msg for _, _, msg in read_decoded(out, ["/smc_state"])]
        assert len(smc_state) > 1000
        assert list(smc_state[-1].name) == sliding_layout(("x", "y"), internal)
        values = np.array([list(msg.position) for msg in smc_state])
        assert np.all(np.isfinite(values))
        if internal:
            assert np.any(values[:, -len(internal):] != values[0, -len(internal):])  # they move
        torques = np.array([list(m.effort) for _, _, m in read_decoded(out, ["/wheel_torques"])])
        assert np.all(np.isfinite(torques))

    # a 3 s run the host interrupts twice is half left out (51 % in CI): made again
    on_a_calm_run(tmp_path, "demo", run, check)


def test_super_twisting_lockstep_matches_offline(tmp_path, ros_env):
    """|s|^(1/2) has an unbounded slope at s = 0: near a zero of s a 1e-11 difference in z_d'
    (the quintic interpolation of windows with points 20 ms apart) moves tau by 2e-8 of its
    size. With points 5 ms apart (an interpolation error ~1000 times smaller) the run equals
    the offline one to 1e-9 in q, q' and tau."""
    from nhsmc_ros.resources import package_file

    data = yaml.safe_load(package_file("config/paper.yaml").read_text())
    overlay = yaml.safe_load(package_file("config/super_twisting.yaml").read_text())
    data["/**/smc_node"]["ros__parameters"]["controller"].update(
        overlay["/**/smc_node"]["ros__parameters"]["controller"])  # its second file
    data["/**/reference_node"]["ros__parameters"]["point_spacing"] = 0.005
    params = tmp_path / "st.yaml"
    params.write_text(yaml.safe_dump(data))
    _, series = lockstep_run(tmp_path, ros_env, "st", str(params))
    assert_matches_offline(series, str(params))


def torques_as_offline(tmp_path, ros_env, params):
    """The lockstep run of the parameter file `params`: its torques equal the offline run's
    to 1e-9 (relative); (the recorded series, the offline record)."""
    from nhsmc_ros.core.config import scenario_from_params
    from nhsmc_ros.core.param_files import load_params_file

    _, series = lockstep_run(tmp_path, ros_env, params.stem, str(params))
    offline = scenario_from_params({**load_params_file(params),
                                    "simulation.duration": DURATION}).simulate()
    k, torques = recorded(series, "/wheel_torques")
    assert (np.abs(torques - offline.tau[k]).max(axis=1)
            / (1.0 + np.abs(offline.tau[k]).max(axis=1))).max() < 1e-9
    return series, offline


def test_plant_node_measures_as_simulate_does(tmp_path, ros_env):
    """plant.noise.* and plant.delay_samples in plant_node: the published state is the true
    state of one sample before plus the seeded noise, the same draws as `simulate`, so the
    lockstep torques equal the offline ones."""
    from nhsmc_ros.resources import package_file
    data = yaml.safe_load(package_file("config/paper.yaml").read_text())
    plant = data["/**/plant_node"]["ros__parameters"]["plant"]
    plant.update({"noise": {"q_std": [0.001], "qd_std": [0.01], "seed": 3},
                  "delay_samples": 1})
    params = tmp_path / "noisy.yaml"
    params.write_text(yaml.safe_dump(data))
    series, offline = torques_as_offline(tmp_path, ros_env, params)
    k, published = recorded(series, "/state")
    late = np.array(k[1:]) - 1  # the true state one sample before
    noise_q = published[1:, :3] - offline.q[late]
    noise_qd = published[1:, 3:] - offline.qd[late]
    assert 0.0008 < noise_q.std() < 0.0012 and 0.008 < noise_qd.std() < 0.012
    assert abs(noise_q.mean()) < 1e-4


def test_encoders_and_the_estimator_in_the_nodes_equal_simulate(tmp_path, ros_env):
    """The suite's `encoders` scenario in lockstep: plant_node quantises the wheel angles to
    4096 ticks and differences them over 1 ms; smc_node reads them through the model-aided
    Kalman filter on positions. The torques equal the offline run's to 1e-9, so the nodes and
    `simulate` share the sensor, the estimator and its time steps."""
    from nhsmc_ros.suite import load_scenarios

    scenario = load_scenarios()["diffdrive_wheels/encoders"].params
    data: dict = {f"/**/{node}": {"ros__parameters": {"system": {"type": "diffdrive"}}}
                  for node in ("plant_node", "smc_node", "reference_node")}
    data["/**/plant_node"]["ros__parameters"]["plant"] = {"noise": {
        "q_step": scenario["plant.noise.q_step"],
        "qd_difference": scenario["plant.noise.qd_difference"]}}
    data["/**/smc_node"]["ros__parameters"]["controller"] = {"estimator": {
        key.rsplit(".", 1)[1]: value for key, value in scenario.items()
        if key.startswith("controller.estimator.")}}
    params = tmp_path / "encoders.yaml"
    params.write_text(yaml.safe_dump(data))
    series, offline = torques_as_offline(tmp_path, ros_env, params)
    k, published = recorded(series, "/state")
    wheels = published[:, 3:5] / scenario["plant.noise.q_step"][3]
    assert np.allclose(wheels, np.round(wheels), atol=1e-6)  # quantised as published
    assert np.abs(offline.tau).max() > 0.1  # a run that drives
