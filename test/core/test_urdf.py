"""The diffdrive parameters read from a URDF (core/urdf.py, `nhsmc model --from-urdf`),
checked against answers computed by hand for config/robot/diffbot.urdf."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from nhsmc_ros.core.urdf import UrdfError, from_urdf
from nhsmc_ros.resources import package_file

DIFFBOT = package_file("config/robot/diffbot.urdf").read_text()


def test_diffbot_by_hand():
    """base_link 8 kg at (0.05, 0, 0.15) with Izz 0.3, caster 0.5 kg at (-0.2, 0, 0.02) with
    Izz 0.001: the chassis is 8.5 kg, its centre of mass c = 0.3 / 8.5 ahead of the axle, its
    yaw inertia 0.3 + 8 (0.05 - c)^2 + 0.001 + 0.5 (0.2 + c)^2 about it. Wheels: 0.5 kg,
    cylinders of radius 0.05 along their link's z, turned by roll -pi/2 onto the lateral axis,
    so the spin inertia is their izz 0.004 and the yaw inertia their iyy 0.002; at y = +-0.2."""
    m = from_urdf(DIFFBOT)
    c = 0.3 / 8.5
    assert m.wheel_joints == ("right_wheel_joint", "left_wheel_joint")
    assert m.mass == pytest.approx(8.5, abs=1e-12)
    assert m.com_offset == pytest.approx(c, abs=1e-12)
    assert m.inertia == pytest.approx(0.3 + 8 * (0.05 - c) ** 2 + 0.001 + 0.5 * (0.2 + c) ** 2,
                                      abs=1e-12)
    assert (m.wheel_mass, m.wheel_inertia, m.wheel_inertia_diameter) == pytest.approx(
        (0.5, 0.004, 0.002), abs=1e-12)
    assert (m.half_axle, m.wheel_radius) == pytest.approx((0.2, 0.05), abs=1e-12)
    assert m.total_mass == pytest.approx(9.5)
    # about the axle midpoint: 0.3 + 8 0.05^2 + 0.001 + 0.5 0.2^2 + 2 (0.002 + 0.5 0.2^2)
    assert m.yaw_inertia_axle == pytest.approx(0.385, abs=1e-12)
    assert m.lateral_com == pytest.approx(0.0, abs=1e-12) and m.notes == ()


def test_the_models_robot_has_the_urdfs_mass_and_yaw_inertia():
    from nhsmc_ros.core.systems import make_system

    m = from_urdf(DIFFBOT)
    params = {k: v for k, v in m.system_params().items() if k != "type"}
    robot = make_system("diffdrive", **params)
    assert robot.total_mass == pytest.approx(m.total_mass, abs=1e-12)
    assert robot.total_inertia == pytest.approx(m.yaw_inertia_axle, abs=1e-12)


def _edit(old, new, text=DIFFBOT):
    assert old in text, old
    return text.replace(old, new)


@pytest.mark.parametrize("text, says", [
    (_edit('type="continuous"', 'type="fixed"').replace('type="continuous"', 'type="fixed"'),
     "caster-only robot"),
    (_edit('<collision><geometry><cylinder radius="0.05" length="0.03"/></geometry></collision>',
           '<collision><geometry><mesh filename="wheel.stl"/></geometry></collision>')
     .replace('<visual><geometry><cylinder radius="0.05" length="0.03"/></geometry></visual>',
              '<visual><geometry><mesh filename="wheel.stl"/></geometry></visual>', 1),
     "give it \\(--wheel-radius\\)"),
    (_edit('<origin xyz="0 0.2 0" rpy="-1.5707963267948966 0 0"/>',
           '<origin xyz="0 0.2 0" rpy="0 0 0"/>'), "is not lateral"),
    (_edit('<origin xyz="0 0.2 0" rpy', '<origin xyz="0.1 0.2 0" rpy'), "not on one axle"),
    (_edit('<robot name="diffbot">', '<robot name="diffbot" '
           'xmlns:xacro="http://www.ros.org/wiki/xacro"><xacro:property name="r" value="1"/>'),
     "xacro"),
    ("<robot", "not XML"),
    (_edit('<mass value="8.0"/>', '<mass value="-1"/>'), "mass -1"),
    (_edit('<link name="caster_link">', '<link name="caster_link2">'), "no link 'caster_link'"),
])
def test_what_it_cannot_read_is_refused_with_the_reason(text, says):
    with pytest.raises(UrdfError, match=says):
        from_urdf(text)


def test_four_continuous_wheels_need_their_names_and_a_mesh_wheel_its_radius():
    extra = _edit('<joint name="right_wheel_joint"', DIFFBOT[DIFFBOT.index(
        '<joint name="left_wheel_joint"'):DIFFBOT.index('<joint name="right_wheel_joint"')]
        .replace("left_wheel", "front_wheel").replace('"0 0.2 0"', '"0.2 0.2 0"')
        + '<joint name="right_wheel_joint"')
    with pytest.raises(UrdfError, match="3 wheel joints found .*--wheel-joints"):
        from_urdf(extra)
    assert from_urdf(extra, ["left_wheel_joint", "right_wheel_joint"]).wheel_joints == (
        "right_wheel_joint", "left_wheel_joint")  # ordered by side: right at negative y
    assert from_urdf(DIFFBOT, wheel_radius=0.07).wheel_radius == 0.07


def test_the_cli_prints_a_parameters_file_the_nodes_take(tmp_path):
    """`nhsmc model --from-urdf` writes plant_node's and smc_node's system.* and
    wheel_joints; `nhsmc simulate --params` of that file runs that robot."""
    out = tmp_path / "diffbot.yaml"
    cli = [sys.executable, "-m", "nhsmc_ros.cli"]
    done = subprocess.run([*cli, "model", "--from-urdf", str(package_file(
        "config/robot/diffbot.urdf")), "--out", str(out)], capture_output=True, text=True,
        timeout=60)
    assert done.returncode == 0, done.stderr
    from nhsmc_ros.core.param_table import resolve
    from nhsmc_ros.core.param_files import load_params_file

    values = resolve(load_params_file(out))
    assert values["system.mass"] == pytest.approx(8.5)
    sim = subprocess.run([*cli, "simulate", "--params", str(out), "--duration", "1", "--json"],
                         capture_output=True, text=True, timeout=120)
    assert sim.returncode == 0, sim.stderr
    assert np.isfinite(json.loads(sim.stdout)["samples"])
    as_json = subprocess.run([*cli, "model", "--from-urdf", str(package_file(
        "config/robot/diffbot.urdf")), "--json"], capture_output=True, text=True, timeout=60)
    assert json.loads(as_json.stdout)["yaw_inertia_axle"] == pytest.approx(0.385)
    bad = subprocess.run([*cli, "model", "--from-urdf", str(package_file(
        "config/robot/diffbot.urdf")), "--system", "wmr"], capture_output=True, text=True,
        timeout=60)
    assert bad.returncode == 2 and "no --params or --system" in bad.stderr, bad.stderr
