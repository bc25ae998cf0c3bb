"""Properties 1-3 and Assumption 1 on random states for the built-in systems."""

import math

import numpy as np
import pytest

from nhsmc_ros.core.systems import DifferentialDriveRobot, WheeledMobileRobot, make_system

SYSTEMS = [WheeledMobileRobot(), WheeledMobileRobot(mass=2.0, inertia=0.3, half_axle=0.4,
                                                     wheel_radius=0.1),
           DifferentialDriveRobot(), DifferentialDriveRobot(com_offset=0.0)]


def random_states(system, count=50, seed=1):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        q = rng.uniform(-3, 3, system.n)
        if isinstance(system, WheeledMobileRobot):
            q[2] = rng.uniform(-1.4, 1.4) + math.pi * rng.integers(-2, 3)
        nu = rng.normal(size=system.p)
        yield q, system.S(q) @ nu


@pytest.mark.parametrize("system", SYSTEMS, ids=lambda s: repr(s))
def test_null_space_and_property3(system):
    for q, _ in random_states(system):
        A, R, S = system.A(q), system.R(q), system.S(q)
        assert A.shape == (system.m, system.n)
        np.testing.assert_allclose(A @ R, 0.0, atol=1e-12)
        np.testing.assert_allclose(R.T @ A.T, 0.0, atol=1e-12)
        np.testing.assert_allclose(A @ S, 0.0, atol=1e-12)
        assert np.linalg.matrix_rank(S) == system.p
        # outputs consistent with (5): z' = dz/dq q' on q' = R z'
        zdot = np.arange(1.0, system.p + 1)
        np.testing.assert_allclose(system.z_dot(q, R @ zdot), zdot, atol=1e-12)


@pytest.mark.parametrize("system", SYSTEMS, ids=lambda s: repr(s))
def test_property1_mbar_symmetric_positive_definite(system):
    for q, _ in random_states(system):
        mbar = system.Mbar(q)
        np.testing.assert_allclose(mbar, mbar.T, atol=1e-12)
        assert np.linalg.eigvalsh(mbar).min() > 0.0


@pytest.mark.parametrize("system", SYSTEMS, ids=lambda s: repr(s))
def test_property2_skew_symmetry_numerically(system):
    h = 1e-6
    for q, qd in random_states(system):
        mbar_dot = (system.Mbar(q + h * qd) - system.Mbar(q - h * qd)) / (2 * h)
        n_mat = mbar_dot - 2.0 * system.Cbar(q, qd)
        scale = 1.0 + np.abs(mbar_dot).max()
        np.testing.assert_allclose(n_mat + n_mat.T, 0.0, atol=1e-5 * scale)
        full = (system.M(q + h * qd) - system.M(q - h * qd)) / (2 * h) - 2 * system.C(q, qd)
        np.testing.assert_allclose(full + full.T, 0.0, atol=1e-5 * (1 + np.abs(full).max()))


@pytest.mark.parametrize("system", SYSTEMS, ids=lambda s: repr(s))
def test_assumption1_ebar_full_rank_and_solve(system):
    rng = np.random.default_rng(3)
    for q, _ in random_states(system):
        ebar = system.Ebar(q)
        np.testing.assert_allclose(ebar, system.R(q).T @ system.E(q), rtol=1e-12, atol=1e-12)
        assert np.linalg.matrix_rank(ebar) == system.p
        u = rng.normal(size=system.p)
        np.testing.assert_allclose(ebar @ system.solve_input(q, u), u, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("system", SYSTEMS, ids=lambda s: repr(s))
def test_analytic_derivatives_match_finite_differences(system):
    h = 1e-6
    for q, qd in random_states(system, 10):
        for f, fdot in ((system.R, system.R_dot), (system.A, system.A_dot),
                        (system.S, system.S_dot)):
            fd = (f(q + h * qd) - f(q - h * qd)) / (2 * h)
            np.testing.assert_allclose(fdot(q, qd), fd, atol=1e-5 * (1 + np.abs(fd).max()))


def test_wmr_singularity_is_documented_and_closed_form_finite():
    robot = WheeledMobileRobot()
    q = np.array([0.0, 0.0, math.pi / 2])
    assert robot.singular(q)
    tau = robot.solve_input(q, np.array([3.0, -1.0]))
    assert np.all(np.isfinite(tau))
    # the y channel loses actuation there (cos factor), the heading channel does not
    assert tau[0] == pytest.approx(-tau[1])


def test_pseudo_inverse_when_overactuated():
    class ThreeWheels(WheeledMobileRobot):
        actuator_names = ("a", "b", "c")

        def E(self, q):
            e = super().E(q)
            return np.hstack([e, e[:, :1]])

        def Ebar(self, q):
            return self.R(q).T @ self.E(q)

        def solve_input(self, q, u):
            return super(WheeledMobileRobot, self).solve_input(q, u)

    robot = ThreeWheels()
    q = np.array([0.0, 0.0, 0.3])
    u = np.array([1.0, 2.0])
    tau = robot.solve_input(q, u)
    assert tau.shape == (3,)
    np.testing.assert_allclose(robot.Ebar(q) @ tau, u, atol=1e-12)
    np.testing.assert_allclose(tau, np.linalg.pinv(robot.Ebar(q)) @ u, atol=1e-12)


def test_bad_physical_parameters_rejected():
    with pytest.raises(ValueError, match="mass"):
        WheeledMobileRobot(mass=-1.0)
    with pytest.raises(ValueError, match="unknown system"):
        make_system("boat")
    with pytest.raises(ValueError, match="no parameter"):
        make_system("wmr", wheel_mass=1.0)
