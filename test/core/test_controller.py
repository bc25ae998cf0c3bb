"""Law (14): validation, the scalar fast path against the general path, limits, finiteness."""

import math

import numpy as np
import pytest

from nhsmc_ros.core.controller import ControllerSettings, NonFiniteInput, TrackingController
from nhsmc_ros.core.laws.base import GainMatrix, LawInput
from nhsmc_ros.core.laws.smc import RobustTerm, SmcGains
from nhsmc_ros.core.systems import DifferentialDriveRobot, WheeledMobileRobot


def smc(**kw) -> ControllerSettings:
    """Law (14) with these gains (Lambda and the torque limits are the controller's)."""
    top = {k: kw.pop(k) for k in ("lambda_", "torque_limit") if k in kw}
    return ControllerSettings(SmcGains(**kw), **top)


def random_inputs(system, rng):
    q = rng.uniform(-2, 2, system.n)
    qd = system.S(q) @ rng.normal(size=system.p)
    return (rng.uniform(0, 5), q, qd, rng.normal(size=system.p), rng.normal(size=system.p),
            rng.normal(size=system.p))


@pytest.mark.parametrize("gains", [
    smc(),
    smc(switching="saturation", eps_mode="constant"),
    smc(switching="tanh", eta_mode="lemma1", bbar=(0.5, 0.4, 0.3, 1.0)),
    smc(torque_limit=[0.7, 1.5]),
])
def test_fast_path_matches_general_path(gains):
    ctrl = TrackingController(WheeledMobileRobot(mass=0.7, half_axle=0.3, wheel_radius=0.1),
                                 gains)
    assert ctrl._fast is not None
    rng = np.random.default_rng(5)
    for _ in range(200):
        args = random_inputs(ctrl.system, rng)
        fast, general = ctrl.step(*args), ctrl.step_general(*args)
        for a, b in zip(fast, general):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


def test_law_14_by_hand():
    robot = WheeledMobileRobot()
    gains = smc(lambda_=[4, 4], k=[10, 10], k_d=[2, 2], eta=5.0,
                            eps_mode="constant", eps0=0.5)
    ctrl = TrackingController(robot, gains)
    q, qd = np.array([0.0, 0.1, 0.2]), np.array([-math.tan(0.2) * 0.3, 0.3, -0.4])
    zd, zd1, zd2 = np.array([0.0, 0.0]), np.array([4.0, 2.0]), np.array([0.0, 0.0])
    out = ctrl.step_general(0.0, q, qd, zd, zd1, zd2)
    e = np.array([0.1, 0.2])
    s = (np.array([0.3, -0.4]) - zd1) + 4 * e
    u = -10 * s - s * 25 / (np.linalg.norm(s) * 5 + 0.5) - 2 * np.sign(s)
    np.testing.assert_allclose(out.s, s)
    np.testing.assert_allclose(out.u, u)
    np.testing.assert_allclose(robot.Ebar(q) @ out.tau, u)


def test_gains_validation_gives_clear_errors():
    robot = WheeledMobileRobot()
    for bad, match in [
        (dict(k=[10.0, -1.0]), "k must be positive definite"),
        (dict(lambda_=[1.0, 2.0, 3.0]), "lambda needs"),
        (dict(k_d=[1.0, 5.0, 0.0, 1.0]), "k_d must be symmetric"),
        (dict(k=[1.0, float("nan")]), "k must be finite"),
        (dict(eps0=0.0), "eps0"),
        (dict(eps_mode="exponential", eps_decay=0.0), "eps_decay"),
        (dict(switching="bang"), "switching"),
        (dict(torque_limit=[1.0, 0.0]), "torque_limit"),
        (dict(bbar=(1.0, 2.0)), "bbar"),
    ]:
        with pytest.raises(ValueError, match=match):
            TrackingController(robot, smc(**bad))


def test_non_diagonal_gains_use_general_path():
    gains = smc(k=[10.0, 1.0, 1.0, 10.0])
    ctrl = TrackingController(WheeledMobileRobot(), gains)
    assert ctrl._fast is None
    out = ctrl.step(0.0, np.zeros(3), np.zeros(3), np.ones(2), np.zeros(2), np.zeros(2))
    assert np.all(np.isfinite(out.tau))


def test_finite_at_theta_pi_over_2():
    ctrl = TrackingController(WheeledMobileRobot())
    for theta in (math.pi / 2, -math.pi / 2, 3 * math.pi / 2):
        q = np.array([0.3, -0.2, theta])
        qd = np.array([-math.sin(theta), math.cos(theta), 0.5])
        for step in (ctrl.step, ctrl.step_general):
            out = step(1.0, q, qd, np.array([0.0, 1.0]), np.array([4.0, 2.0]), np.zeros(2))
            assert np.all(np.isfinite(out.tau)) and np.all(np.isfinite(out.u))


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_inputs_raise_catchable_error(bad):
    for system in (WheeledMobileRobot(), DifferentialDriveRobot()):
        ctrl = TrackingController(system)
        q = np.zeros(system.n)
        q[1] = bad
        with pytest.raises(NonFiniteInput):
            ctrl.step(0.0, q, np.zeros(system.n), np.zeros(2), np.zeros(2), np.zeros(2))
        with pytest.raises(NonFiniteInput):
            ctrl.step(0.0, np.zeros(system.n), np.zeros(system.n), np.zeros(2),
                      np.array([bad, 0.0]), np.zeros(2))
        assert issubclass(NonFiniteInput, ValueError)


def test_torque_limits_hold_and_are_reported():
    ctrl = TrackingController(DifferentialDriveRobot(), smc(torque_limit=0.5))
    out = ctrl.step(0.0, np.zeros(5), np.zeros(5), np.array([100.0, -100.0]), np.zeros(2),
                    np.zeros(2))
    assert out.saturated and np.all(np.abs(out.tau) <= 0.5)


def test_switching_functions_and_epsilon():
    robot = WheeledMobileRobot()
    s = np.array([-0.2, 0.01])
    sat = TrackingController(robot, smc(switching="saturation",
                                                       boundary_layer=0.05))
    np.testing.assert_allclose(sat.law.switch(s), [-1.0, 0.2])
    tanh = TrackingController(robot, smc(switching="tanh", boundary_layer=0.05))
    np.testing.assert_allclose(tanh.law.switch(s), np.tanh(s / 0.05))
    sign = TrackingController(robot, smc(eps0=2.0, eps_decay=0.5))
    np.testing.assert_allclose(sign.law.switch(s), [-1.0, 1.0])
    assert sign.epsilon(0.0) == 2.0
    assert sign.epsilon(2.0) == pytest.approx(2.0 * math.exp(-1.0))


def test_lemma1_upper_bound():
    term = RobustTerm([SmcGains(eta_mode="lemma1", bbar=(1.0, 2.0, 3.0, 4.0)).validated(2)])
    zr1, zr2, qd = np.array([3.0, 4.0]), np.array([0.0, 2.0]), np.array([0.0, 0.0, 2.0])
    zero = np.zeros((2, 1))
    x = LawInput(0.0, zero, zero, zero, zr1[:, None], zr2[:, None], qd[:, None],
                 GainMatrix([np.eye(2)]), lambda a, w: a)
    assert term(x)[1][0] == pytest.approx(1 * 2 + 2 * 5 + 3 * 5 * 2 + 4)
