"""The MuJoCo plant (plant.engine: mujoco): the generated model carries the system's parameters,
the state and the slip read off MuJoCo are the system's q, q' and A(q) q', it rolls like the
exact plant while traction lasts and slips, visibly, when it does not; model files and their
mapping; clear errors."""

from __future__ import annotations

import math
import re
import subprocess
import sys

import numpy as np
import pytest

from nhsmc_ros.core.config import scenario_from_params
from nhsmc_ros.core.disturbances import Disturbance
from nhsmc_ros.core.errors import ConfigError
from nhsmc_ros.core.metrics import slip_metrics
from nhsmc_ros.core.mjcf import MujocoSettings, robot_mjcf
from nhsmc_ros.core.mujoco_plant import MujocoPlant, PlantUnstable
from nhsmc_ros.core.param_files import load_params_file
from nhsmc_ros.core.plant import Plant
from nhsmc_ros.core.systems import DifferentialDriveRobot, WheeledMobileRobot
from nhsmc_ros.resources import package_file

mujoco = pytest.importorskip("mujoco")

DD, WMR = DifferentialDriveRobot(), WheeledMobileRobot()
FIGURE8 = "config/mujoco_diffdrive.yaml"


def drive(plant, torques, seconds, dt=1e-3):
    for k in range(int(round(seconds / dt))):
        plant.step(k * dt, dt, torques)


@pytest.mark.parametrize("system", [DD, WMR], ids=["diffdrive", "wmr"])
def test_the_generated_model_has_the_systems_mass_and_inertia(system):
    plant = MujocoPlant(system)
    full = np.zeros((plant.model.nv, plant.model.nv))
    mujoco.mj_fullM(plant.model, plant.data, full)
    v = plant._vadr
    mass, yaw = full[v, v], full[v + 5, v + 5]  # free joint: x at the base origin, yaw there
    M = system.M(np.zeros(system.n))
    assert mass == pytest.approx(M[0, 0], rel=1e-9)
    assert yaw == pytest.approx(M[2, 2], rel=1e-9)
    wheels = [full[d, d] for d in plant._wv]
    if system is DD:
        assert wheels == pytest.approx([DD.wheel_inertia] * 2, rel=1e-9)
    else:  # Section IV's wheels are massless: ours carry 1 % of the mass, a 1 % model error
        assert 2 * wheels[0] / WMR.wheel_radius ** 2 == pytest.approx(0.01 * WMR.mass)
    names = {mujoco.mj_id2name(plant.model, mujoco.mjtObj.mjOBJ_ACTUATOR, i)
             for i in range(plant.model.nu)}
    assert names == set(system.actuator_names)


def test_reset_puts_the_robot_at_rest_on_the_floor_and_it_stays_there():
    q0 = np.array([1.0, -2.0, 0.3 + 2 * math.pi, 0.1, -0.2])
    plant = MujocoPlant(DD)
    plant.reset(q0, np.zeros(5))
    assert np.abs(plant.q - q0).max() < 1e-9 and np.abs(plant.qd).max() < 1e-6
    drive(plant, [0.0, 0.0], 1.0)
    assert np.abs(plant.q - q0).max() < 1e-5
    assert np.abs(plant.slip()).max() < 1e-5


def test_the_state_is_the_systems_q_and_the_slip_is_the_constraint_residual():
    """Slipping hard on ice: the slip published is A(q) q' of the system (lateral, then each
    wheel's rolling constraint), and the exact plant's equations no longer hold."""
    plant = MujocoPlant(DD, settings=MujocoSettings(friction=(0.05, 0.005, 0.0001)))
    for k in range(400):
        plant.step(k * 1e-3, 1e-3, [4.0, -3.0] if k < 200 else [4.0, 4.0])
        np.testing.assert_allclose(plant.slip(), DD.A(plant.q) @ plant.qd, atol=1e-6)
    assert np.abs(plant.slip()[1:]).max() > 1.0
    assert plant.constraint_residual() == pytest.approx(np.abs(plant.slip()).max())


def test_with_ample_friction_it_rolls_as_the_exact_plant():
    exact, mj = Plant(DD), MujocoPlant(DD)
    for plant in (exact, mj):
        drive(plant, [0.4, 0.25], 2.0)
    travelled = float(np.hypot(*exact.q[:2]))
    assert travelled > 0.5
    assert np.abs(mj.q[:2] - exact.q[:2]).max() < 0.01 * travelled
    assert abs(mj.q[2] - exact.q[2]) < 0.01 * abs(exact.q[2])
    assert np.abs(mj.slip()).max() < 0.01  # the contacts' compliance in the turn: ~1 %


def test_torsional_friction_is_a_scrub_torque_against_turning():
    plain = MujocoPlant(DD)
    scrub = MujocoPlant(DD, settings=MujocoSettings(friction=(1.0, 0.005, 0.0)))
    for plant in (plain, scrub):
        drive(plant, [0.4, 0.25], 2.0)
    assert scrub.q[2] < 0.7 * plain.q[2]


def test_the_heading_is_continuous_past_a_full_turn():
    plant = MujocoPlant(DD)
    headings = []
    for k in range(6000):
        plant.step(k * 1e-3, 1e-3, [0.3, -0.3])
        headings.append(plant.q[2])
    assert headings[-1] > 2.5 * math.pi
    assert np.abs(np.diff(headings)).max() < 0.01


def test_a_disturbance_pushes_as_in_the_exact_plant():
    """d of (1) enters as generalized forces: -d_x along x at the axle midpoint."""
    d = Disturbance(5, "constant", value=(-2.0, 0.0, 0.0, 0.0, 0.0))
    exact, mj = Plant(DD, d), MujocoPlant(DD, d)
    for plant in (exact, mj):
        drive(plant, [0.0, 0.0], 1.0)
    assert exact.q[0] > 0.05
    assert mj.q[0] == pytest.approx(exact.q[0], rel=0.02)


def test_runs_are_bit_identical_and_snapshot_restore_repeats_a_step():
    params = {**load_params_file(package_file(FIGURE8)), "simulation.duration": 0.5}
    a, b = (scenario_from_params(params).simulate() for _ in range(2))
    assert np.array_equal(a.q, b.q) and np.array_equal(a.tau, b.tau)
    assert np.array_equal(a.slip, b.slip)
    plant = MujocoPlant(DD)
    drive(plant, [0.5, 0.1], 0.1)
    state = plant.snapshot()
    plant.step(0.1, 1e-3, [1.0, -1.0])
    once = (plant.q.copy(), plant.qd.copy(), plant.slip().copy())
    plant.restore(state)
    plant.step(0.1, 1e-3, [1.0, -1.0])
    assert all(np.array_equal(x, y) for x, y in zip(once, (plant.q, plant.qd, plant.slip())))


def test_the_figure_eight_tracks_within_twice_the_exact_plants_error():
    """The issue's target: ample friction, the planar look-ahead figure-eight; the slip is
    reported and small once settled."""
    params = load_params_file(package_file(FIGURE8))
    exact = scenario_from_params({**params, "plant.engine": "exact"})
    mj = scenario_from_params(params)
    e0 = exact.metrics(exact.simulate())
    record = mj.simulate()
    e1 = mj.metrics(record)
    for z in ("x", "y"):
        assert e1["max_abs_e_after_settle"][z] <= 2.0 * e0["max_abs_e_after_settle"][z], (e0, e1)
    assert e1["max_cross_track_after_settle"] <= 2.0 * e0["max_cross_track_after_settle"]
    assert max(e1["slip"]["max_abs_after_settle"].values()) < 0.02
    assert "slip" not in e0 and e0["constraint_residual_max"] < 1e-9


def test_section_iv_tracks_with_traction_and_recovers_after_slipping():
    """The paper's robot (0.5 kg on wheels of 1 m) needs a friction coefficient up to 14 in
    its first 0.1 s and up to 1.3 once settled. With |tau| <= 2 N m: at mu 20 it tracks; at
    mu 1.4 its wheels spin while it reaches and at the demand's peaks (slip of metres per
    second, against a creep of 0.08 m/s at mu 20), the torque stays finite and within the
    limit, and it tracks again whenever traction returns."""
    def run(mu):
        sc = scenario_from_params({"plant.engine": "mujoco", "plant.friction": [mu, 0.0, 0.0],
                                   "controller.torque_limit": [2.0]})
        record = sc.simulate()
        return record, sc.metrics(record)

    grip, m_grip = run(20.0)
    slip, m_slip = run(1.4)
    late = grip.t >= 3.0
    assert np.abs(grip.e[late]).max() < 0.02
    assert np.all(np.isfinite(slip.tau)) and np.abs(slip.tau).max() <= 2.0 + 1e-12
    assert np.abs(slip.slip[:, 1:]).max() > 1.0  # the wheels spin: visible
    assert np.abs(grip.slip[:, 1:]).max() < 0.2
    assert np.abs(slip.e[late]).max() < 0.03
    assert m_slip["slip"]["slipping_share"] > m_grip["slip"]["slipping_share"]


def test_an_unstable_simulation_is_a_clear_error_not_a_reset_robot(tmp_path, monkeypatch):
    """MuJoCo's own warning is quoted, not printed, and no MUJOCO_LOG.TXT is left behind."""
    monkeypatch.chdir(tmp_path)
    sc = scenario_from_params({"plant.engine": "mujoco"})  # the paper's torques on mu = 1
    with pytest.raises(PlantUnstable, match=r"MuJoCo became unstable at t = .* \(MuJoCo: Nan, "
                                            r"Inf or huge value in QACC.*lower "
                                            "controller.torque_limit"):
        sc.simulate()
    assert list(tmp_path.iterdir()) == []


def renamed_model(tmp_path, drop: str = "") -> str:
    text = robot_mjcf(DD, MujocoSettings())
    for old, new in (("base_link", "chassis_body"), ("wheel_right_joint", "rj"),
                     ("wheel_left_joint", "lj"), ('motor name="wheel_right"', 'motor name="mr"'),
                     ('motor name="wheel_left"', 'motor name="ml"')):
        text = text.replace(old, new)
    if drop:
        text = re.sub(drop, "", text, flags=re.S)
    path = tmp_path / "robot.xml"
    path.write_text(text)
    return str(path)


MAPPING = {"plant.mujoco.base_body": "chassis_body", "plant.mujoco.wheel_joints": ["rj", "lj"],
           "plant.mujoco.actuators": ["mr", "ml"]}


def test_a_users_model_file_with_its_own_names_runs_as_the_generated_one(tmp_path):
    params = {**load_params_file(package_file(FIGURE8)), "simulation.duration": 0.5}
    generated = scenario_from_params(params).simulate()
    own = scenario_from_params({**params, "plant.model_file": renamed_model(tmp_path),
                                **MAPPING}).simulate()
    assert np.array_equal(own.q, generated.q) and np.array_equal(own.tau, generated.tau)


@pytest.mark.parametrize("drop, mapping, message", [
    ("<actuator>.*</actuator>", MAPPING, r"has no actuator 'mr' \(plant.mujoco.actuators\); "
                                         r"its actuators: \[\]"),
    ("", {**MAPPING, "plant.mujoco.base_body": "base_link"},
     r"has no body 'base_link' \(plant.mujoco.base_body\); its bodies: \['world', "
     r"'chassis_body'"),
    ("", {**MAPPING, "plant.mujoco.wheel_joints": ["rj", "nope"]},
     r"has no joint 'nope' \(plant.mujoco.wheel_joints\); its joints: \['root', 'rj', 'lj'\]"),
    ("", {**MAPPING, "plant.mujoco.wheel_joints": ["root", "lj"]}, "must be hinge joints"),
    ('<freejoint name="root" />', MAPPING, "has no free joint"),
    ("", {**MAPPING, "plant.friction": [0.5, 0.005, 0.0001]},
     "plant.friction describe the generated model"),
    ("", {**MAPPING, "plant.mujoco.actuators": ["mr"]}, "needs 2 names"),
])
def test_a_model_file_that_lacks_something_is_named(tmp_path, drop, mapping, message):
    params = {"system.type": "diffdrive", "plant.engine": "mujoco",
              "plant.model_file": renamed_model(tmp_path, drop), **mapping}
    with pytest.raises(ConfigError, match=message):
        scenario_from_params(params).plant()


def test_a_missing_or_broken_model_file_is_named(tmp_path):
    base = {"system.type": "diffdrive", "plant.engine": "mujoco"}
    with pytest.raises(ConfigError, match="plant.model_file '/nonexistent.xml' is not a file"):
        scenario_from_params({**base, "plant.model_file": "/nonexistent.xml"}).plant()
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body></mujoco>")
    with pytest.raises(ConfigError, match="MuJoCo cannot load it"):
        scenario_from_params({**base, "plant.model_file": str(bad)}).plant()


URDF = """<robot name="r">
  <link name="base_link">
    <inertial><origin xyz="0.05 0 -0.05"/><mass value="10"/>
      <inertia ixx="0.25" iyy="0.25" izz="0.5" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="0.2 0 -0.0375"/><geometry><sphere radius="0.0125"/></geometry>
    </collision>
    <collision><origin xyz="-0.2 0 -0.0355"/><geometry><sphere radius="0.0125"/></geometry>
    </collision>
  </link>
  <link name="wheel_r"><inertial><mass value="0.5"/>
    <inertia ixx="0.0025" iyy="0.005" izz="0.0025" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><geometry><sphere radius="0.05"/></geometry></collision></link>
  <link name="wheel_l"><inertial><mass value="0.5"/>
    <inertia ixx="0.0025" iyy="0.005" izz="0.0025" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><geometry><sphere radius="0.05"/></geometry></collision></link>
  <joint name="right" type="continuous"><parent link="base_link"/><child link="wheel_r"/>
    <origin xyz="0 -0.2 0"/><axis xyz="0 1 0"/></joint>
  <joint name="left" type="continuous"><parent link="base_link"/><child link="wheel_l"/>
    <origin xyz="0 0.2 0"/><axis xyz="0 1 0"/></joint>
</robot>
"""


def test_a_urdf_is_completed_and_tracks_as_the_generated_model(tmp_path):
    """A URDF has no free joint, motors or floor: the plant adds them (and the contacts of
    plant.friction on the wheels) and the robot tracks as the generated one does."""
    path = tmp_path / "robot.urdf"
    path.write_text(URDF)
    params = {**load_params_file(package_file(FIGURE8)), "simulation.duration": 3.0}
    generated = scenario_from_params(params).simulate().metrics()
    urdf = scenario_from_params({**params, "plant.model_file": str(path),
                                 "plant.mujoco.wheel_joints": ["right", "left"]})
    metrics = urdf.simulate().metrics()
    for z in ("x", "y"):
        assert metrics["max_abs_e_after_settle"][z] == pytest.approx(
            generated["max_abs_e_after_settle"][z], rel=0.05)
    with pytest.raises(ConfigError, match="plant.mujoco.com_height describe"):
        scenario_from_params({**params, "plant.model_file": str(path),
                              "plant.mujoco.com_height": 0.1})


def test_the_shipped_models_are_the_generated_ones():
    for system in (DD, WMR):
        text = package_file(f"models/{system.name}.xml").read_text()
        assert text == robot_mjcf(system, MujocoSettings())


@pytest.mark.parametrize("params, message", [
    ({"plant.friction": [1.0, 0.1]}, "plant.friction needs 3 finite values"),
    ({"plant.friction": [-1.0, 0.0, 0.0]}, "plant.friction needs 3 finite values >= 0"),
    ({"plant.mujoco.solref": [0.0, 1.0]}, "plant.mujoco.solref needs 2 positive values"),
    ({"plant.mujoco.integrator": "leapfrog"}, "plant.mujoco.integrator must be one of"),
    ({"plant.mujoco.com_height": -0.1}, "plant.mujoco.com_height must be >= 0"),
    ({"plant.engine": "bullet"}, "plant.engine must be one of"),
])
def test_bad_mujoco_settings_are_named(params, message):
    with pytest.raises(ConfigError, match=message):
        scenario_from_params({"plant.engine": "mujoco", **params})


def test_slip_metrics_skip_missing_samples():
    t = np.arange(5) * 0.5
    slip = np.array([[0.0, 0.2, 0.0], [np.nan] * 3, [0.0, 0.001, 0.0], [0.003, 0.0, 0.0],
                     [0.0, 0.0, -0.02]])
    m = slip_metrics(t, slip, ("lateral", "a", "b"), settle_s=1.0, tolerance=0.01)
    assert m["max_abs"] == {"lateral": 0.003, "a": 0.2, "b": 0.02}
    assert m["max_abs_after_settle"] == {"lateral": 0.003, "a": 0.001, "b": 0.02}
    assert m["slipping_share"] == 0.5 and m["samples"] == 4


def test_without_mujoco_the_engine_is_a_one_line_error_and_exact_still_runs(tmp_path):
    (tmp_path / "mujoco.py").write_text("raise ImportError('no mujoco here')\n")
    env = {"PYTHONPATH": str(tmp_path), "PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}
    run = [sys.executable, "-m", "nhsmc_ros.cli", "simulate", "--duration", "0.2", "--json"]
    proc = subprocess.run([*run, "--engine", "mujoco"], capture_output=True, text=True,
                          timeout=60, env=env)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "nhsmc: plant.engine mujoco needs the mujoco package (about 200 MB): pip install "
        "mujoco"]
    proc = subprocess.run(run, capture_output=True, text=True, timeout=60, env=env)
    assert proc.returncode == 0, proc.stderr


def test_measurement_noise_and_delay_apply_to_the_mujoco_plant_as_to_the_exact_one():
    """plant.noise.* and plant.delay_samples are the sensor's, whatever the engine: the
    controller sees the noisy, delayed state, the record holds the true one."""
    params = {**load_params_file(package_file(FIGURE8)), "simulation.duration": 1.0}
    clean = scenario_from_params(params).simulate()
    noisy = scenario_from_params({**params, "plant.noise.q_std": [0.001],
                                  "plant.delay_samples": 1}).simulate()
    assert not np.array_equal(clean.tau, noisy.tau)
    again = scenario_from_params({**params, "plant.noise.q_std": [0.001],
                                  "plant.delay_samples": 1}).simulate()
    assert np.array_equal(noisy.tau, again.tau)  # seeded
    assert np.abs(noisy.q - clean.q).max() < 0.05  # still tracking: the truth, not the noise
