"""The paper's Section IV scenario and the second system, offline."""

import math

import numpy as np
import pytest

from nhsmc_ros.core.config import scenario_from_params
from nhsmc_ros.core.errors import ConfigError
from nhsmc_ros.core.metrics import compute_metrics
from nhsmc_ros.core.param_files import load_params_file


def run(params, duration=None):
    if duration is not None:
        params = {**params, "simulation.duration": duration}
    sc = scenario_from_params(params)
    record = sc.simulate()
    return record, sc.metrics(record)


@pytest.fixture(scope="module")
def paper():
    return run({})


def test_paper_scenario_reproduces_the_figures(paper):
    res, m = paper
    np.testing.assert_allclose(res.s[0], [-4.0, -2.0])
    assert m["reaching_time_s"] is not None and m["reaching_time_s"] <= 0.3
    for name in ("y", "theta"):
        assert m["max_abs_e_after_settle"][name] < 0.02
        assert m["rms_e"][name] < 0.005
    assert m["constraint_residual_max"] < 1e-9
    # the sign term chatters at the sampling rate (Figures 5-6)
    flips = np.count_nonzero(np.diff(np.sign(res.s[2000:, 0])))
    assert flips > 1000
    assert m["x_drift_end"] is not None and abs(m["x_drift_end"]) < 0.5


def test_boundary_layer_chatters_far_less_at_comparable_error(paper):
    _, sign = paper
    _, smooth = run({"controller.smc.switching": "saturation"})
    for a in ("wheel_1", "wheel_2"):
        assert smooth["chattering_tv_per_s"][a] < 0.05 * sign["chattering_tv_per_s"][a]
    for z in ("y", "theta"):
        assert smooth["max_abs_e_after_settle"][z] < 0.02
        assert smooth["rms_e"][z] < 0.005


def test_model_mismatch_and_random_disturbance_still_track():
    _, m = run({"plant.system.mass": 0.8, "plant.system.inertia": 0.35,
                "plant.disturbance.type": "random", "plant.disturbance.std": 0.5,
                "plant.disturbance.seed": 3}, duration=5.0)
    assert max(m["max_abs_e_after_settle"].values()) < 0.05


def test_same_controller_tracks_on_the_differential_drive_robot():
    res, m = run({"system.type": "diffdrive"}, duration=6.0)
    assert m["reaching_time_s"] is not None and m["reaching_time_s"] < 1.0
    assert max(m["max_abs_e_after_settle"].values()) < 0.02
    assert m["constraint_residual_max"] < 1e-9
    assert np.ptp(res.q[:, 0]) > 0.1  # it really drives
    assert "x_drift_end" not in m


def test_lemma1_bound_tracks_the_paper_reference():
    _, m = run({"controller.smc.eta_mode": "lemma1", "controller.smc.bbar": [0.5, 0.1, 0.05, 1.5]},
               duration=4.0)
    assert m["reaching_time_s"] <= 0.3
    assert max(m["max_abs_e_after_settle"].values()) < 0.02


def test_metrics_by_hand():
    t = np.array([0.0, 0.5, 1.0, 1.5, 2.0])
    e = np.array([[1.0, 0.0], [0.5, 0.1], [0.1, -0.2], [0.0, 0.2], [-0.1, 0.0]])
    s = np.array([[1.0, 0.0], [0.06, 0.0], [0.04, 0.0], [0.0, 0.0], [0.0, 0.0]])
    tau = np.array([[0.0], [1.0], [-1.0], [-1.0], [0.0]])
    m = compute_metrics(t, e, e, s, tau, output_names=("a", "b"), actuator_names=("w",))
    assert m["reaching_time_s"] == 1.0
    assert m["max_abs_e_after_settle"] == {"a": 0.1, "b": 0.2}
    assert m["rms_e"]["a"] == pytest.approx(math.sqrt((0.01 + 0 + 0.01) / 3))
    assert m["chattering_tv_per_s"]["w"] == pytest.approx(4.0 / 2.0)
    assert m["max_abs_tau"]["w"] == 1.0


def test_ros_parameter_file_is_read_by_the_core(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text("""
smc_node:
  ros__parameters:
    system: {type: wmr, mass: 0.5}
    controller: {smc: {k: [12.0, 12.0], switching: tanh}}
    state_timeout: 0.1
plant_node:
  ros__parameters:
    system: {type: wmr, mass: 0.9}
    plant: {substeps: 2}
""")
    params = load_params_file(path)
    assert params["controller.smc.k"] == [12.0, 12.0]
    assert params["plant.system.mass"] == 0.9 and params["system.mass"] == 0.5
    assert "state_timeout" not in params
    sc = scenario_from_params(params)
    assert sc.truth.mass == 0.9 and sc.model.mass == 0.5 and sc.substeps == 2


@pytest.mark.parametrize("params,match", [
    ({"controller.kk": 1.0}, "unknown parameter"),
    ({"controller.smc.k": "ten"}, "controller.smc.k must be a list of numbers"),
    ({"controller.smc.eta": float("inf")}, "must be finite"),
    ({"controller.smc.switching": "bang"}, "must be one of"),
    ({"plant.substeps": 0.5}, "must be an integer"),
    ({"system.type": "boat"}, "unknown system"),
    ({"plant.q0": [0.0, 1.0]}, "plant.q0"),
    ({"controller.smc.k": [1.0, -1.0]}, "^controller.smc.k must be positive definite"),
    ({"controller.lambda": [1.0, 2.0, 3.0]}, "^controller.lambda needs 1 "),
    ({"controller.smc.k_d": [1.0, 5.0, 0.0, 1.0]}, "^controller.smc.k_d must be symmetric"),
    ({"controller.smc.eps_decay": 0.0}, "^controller.smc.eps_decay must be > 0"),
    ({"controller.smc.bbar": [0.0, 1.0]}, "^controller.smc.bbar needs 4 values"),
    ({"controller.torque_limit": [1.0, 2.0, 3.0]}, "^controller.torque_limit needs 1 or 2"),
    ({"system.mass": -1.0}, "^system.mass must be a positive finite number"),
    ({"plant.system.inertia": 0.0}, "^plant.system.inertia must be a positive"),
])
def test_bad_parameters_rejected_with_reason(params, match):
    with pytest.raises(ConfigError, match=match):
        scenario_from_params(params)


def test_the_record_gives_named_columns_and_the_system_hook(paper):
    res, m = paper
    cols = res.columns()
    assert list(cols)[:4] == ["t", "q_x", "q_y", "q_theta"]
    assert {"e_y", "e_dot_theta", "s1", "u2", "eta", "saturated", "tau_wheel_1"} <= set(cols)
    assert m["system"] == "wmr" and m["x_drift_end"] == res.system.run_metrics(
        res.t, res.q, res.zd, res.zd_dot, 1.0)["x_drift_end"]
    z = np.array([res.system.z(q) for q in res.q])  # the output map (5), not e + z_d
    np.testing.assert_allclose(res.z, z, atol=1e-12)
    np.testing.assert_allclose(res.zd, np.array([res.system.z(q) for q in res.q]) - res.e,
                               atol=1e-12)


def test_a_former_parameter_name_is_refused_with_its_new_one_and_read_in_a_recording(
        tmp_path):
    """Law (14)'s parameters moved under controller.smc: a file or a scenario with the old
    flat name (`controller.k`) is refused naming the new one, never run on the defaults; an
    older recording's configuration is read by today's names."""
    from nhsmc_ros.analysis import run_configuration
    from nhsmc_ros.core.param_table import resolve

    with pytest.raises(ConfigError, match=r"controller\.k is now controller\.smc\.k$"):
        scenario_from_params({"controller.k": [12.0, 12.0]})
    for text in ("controller:\n  switching: tanh\n",
                 "/**/smc_node:\n  ros__parameters:\n    controller: {switching: tanh}\n"):
        path = tmp_path / "old.yaml"
        path.write_text(text)
        with pytest.raises(ConfigError, match="controller.switching is now "
                                              "controller.smc.switching"):
            scenario_from_params(load_params_file(path))
    recorded = {"/smc_node": {"node": "/smc_node", "role": "controller", "parameters": {
        "system.type": "wmr", "controller.k": [12.0, 12.0], "controller.switching": "tanh",
        "controller.adaptive.sigma": 0.2}}}
    values, source = run_configuration(recorded, None)
    assert source == "recording (/smc_node)"
    assert values["controller.smc.k"] == [12.0, 12.0]
    assert values["controller.smc.switching"] == "tanh"
    assert values["controller.smc.adaptive.sigma"] == 0.2
    assert resolve({})["controller.smc.switching"] == "sign"  # those were not the defaults
