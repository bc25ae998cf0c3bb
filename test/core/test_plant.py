"""Plant: the general forms agree with each other and with the Section IV fast path."""

import math

import numpy as np
import pytest

from nhsmc_ros.core.disturbances import Disturbance
from nhsmc_ros.core.plant import Plant
from nhsmc_ros.core.systems import DifferentialDriveRobot, WheeledMobileRobot


def run(plant, tau_fn, steps=2000, dt=1e-3):
    for k in range(steps):
        plant.step(k * dt, dt, tau_fn(k * dt))
    return plant.q.copy(), plant.qd.copy()


def tau_wmr(t):
    return np.array([0.3 * math.sin(3 * t) + 0.1, 0.2 * math.cos(2 * t)])


@pytest.mark.parametrize("dist", ["none", "paper"])
def test_fast_reduced_constrained_agree_for_wmr(dist):
    robot = WheeledMobileRobot(mass=0.8, inertia=0.3, half_axle=0.5, wheel_radius=0.2)
    results = []
    for method in ("fast", "reduced", "constrained"):
        plant = Plant(robot, Disturbance(3, dist), method, substeps=2)
        plant.reset([0.1, -0.2, 1.3], robot.S([0, 0, 1.3]) @ np.array([0.5, -0.4]))
        results.append(run(plant, tau_wmr))
        assert plant.constraint_residual() < 1e-9
    for q, qd in results[1:]:
        np.testing.assert_allclose(q, results[0][0], atol=1e-9)
        np.testing.assert_allclose(qd, results[0][1], atol=1e-9)


def test_reduced_and_constrained_agree_for_diffdrive_and_keep_constraints():
    robot = DifferentialDriveRobot()
    out = []
    for method in ("reduced", "constrained"):
        plant = Plant(robot, Disturbance(5, "sinusoid", amplitude=(0.5, 0.2, 0.1, 0.0, 0.0)),
                      method, substeps=1)
        plant.reset(np.zeros(5), robot.S(np.zeros(5)) @ np.array([2.0, 1.0]))
        out.append(run(plant, lambda t: np.array([0.05 * math.sin(t), 0.04]), 3000))
        assert plant.constraint_residual() < 1e-9
    np.testing.assert_allclose(out[0][0], out[1][0], atol=1e-8)
    np.testing.assert_allclose(out[0][1], out[1][1], atol=1e-8)


def test_wmr_energy_matches_work_without_disturbance():
    robot = WheeledMobileRobot()
    plant = Plant(robot, substeps=4)
    dt, power = 1e-3, 0.0
    for k in range(3000):
        tau = tau_wmr(k * dt)
        nu0 = plant.nu.copy()
        plant.step(k * dt, dt, tau)
        nu_mid = 0.5 * (nu0 + plant.nu)
        power += dt * (tau[0] + tau[1]) / robot.wheel_radius * nu_mid[0] + dt * (
            robot.half_axle * (tau[0] - tau[1]) / robot.wheel_radius) * nu_mid[1]
    v, w = plant.nu
    energy = 0.5 * robot.mass * v * v + 0.5 * robot.inertia * w * w
    assert energy == pytest.approx(power, rel=1e-6)


def test_constraint_force_balances_the_robot():
    robot = WheeledMobileRobot()
    plant = Plant(robot, method="constrained")
    plant.reset([0, 0, 0.4], robot.S([0, 0, 0.4]) @ np.array([1.0, 2.0]))
    lam = plant.constraint_force(0.0, np.zeros(2))
    # a robot turning at omega with speed v needs lateral force m v omega (centripetal)
    assert abs(lam[0]) == pytest.approx(robot.mass * 1.0 * 2.0, rel=1e-9)


def test_bad_initial_state_and_options_rejected():
    robot = WheeledMobileRobot()
    with pytest.raises(ValueError, match="violates the constraint"):
        Plant(robot).reset(np.zeros(3), np.array([1.0, 0.0, 0.0]))
    with pytest.raises(ValueError, match="need 3 values"):
        Plant(robot).reset(np.zeros(2), np.zeros(3))
    with pytest.raises(ValueError, match="substeps"):
        Plant(robot, substeps=0)
    with pytest.raises(ValueError, match="fast plant"):
        Plant(DifferentialDriveRobot(), method="fast")


def test_disturbances():
    paper = Disturbance(3, "paper")
    np.testing.assert_allclose(paper(1.0), [0.0, math.sin(1.0), math.cos(1.0)])
    assert paper.at(1.0) == pytest.approx(tuple(paper(1.0)))
    const = Disturbance(3, "constant", value=(1.0, 2.0, 3.0))
    np.testing.assert_allclose(const(5.0), [1, 2, 3])
    sine = Disturbance(3, "sinusoid", amplitude=(1.0, 0.0, 2.0), frequency=0.5)
    np.testing.assert_allclose(sine(0.5), np.array([1, 0, 2]) * math.sin(math.pi * 0.5))
    rnd = Disturbance(3, "random", std=0.3, cutoff=2.0, seed=4)
    t = np.linspace(0, 200, 20001)
    samples = np.array([rnd(x) for x in t])
    np.testing.assert_allclose(samples.std(axis=0), 0.3, rtol=0.25)
    again = Disturbance(3, "random", std=0.3, cutoff=2.0, seed=4)
    np.testing.assert_array_equal(again(12.3), rnd(12.3))
    assert not np.array_equal(Disturbance(3, "random", std=0.3, seed=5)(12.3), rnd(12.3))
    spectrum = np.abs(np.fft.rfft(samples[:, 0]))
    freqs = np.fft.rfftfreq(len(t), t[1] - t[0])
    assert spectrum[freqs > 2.5].max() < 0.05 * spectrum.max()
    with pytest.raises(ValueError, match="needs 3 values"):
        Disturbance(3, "constant", value=(1.0,))
    with pytest.raises(ValueError, match="type"):
        Disturbance(3, "gust")


def test_snapshot_and_restore_give_back_the_same_steps():
    for method in ("fast", "reduced", "constrained"):
        plant = Plant(WheeledMobileRobot(), Disturbance(3, "paper"), method)
        plant.reset([0.1, 0.2, 0.3], [0.0, 0.0, 0.5])
        start = plant.snapshot()
        plant.step(0.0, 0.001, [1.0, -2.0])
        ahead = plant.snapshot()
        plant.restore(start)
        plant.step(0.0, 0.001, [1.0, -2.0])
        assert all(np.array_equal(a, b) for a, b in zip(ahead, plant.snapshot()))
        plant.restore(start)
        assert plant.q.tolist() == [0.1, 0.2, 0.3]
