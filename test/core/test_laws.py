"""The laws beside (14): super-twisting, the adaptive bound of Remark 5, the two baselines,
their integral states and anti-windup."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nhsmc_ros.core.config import scenario_from_params
from nhsmc_ros.core.param_table import resolve
from nhsmc_ros.core import laws
from nhsmc_ros.core.controller import ControllerSettings, TrackingController
from nhsmc_ros.core.laws.pid import PidGains
from nhsmc_ros.core.laws.smc import AdaptiveGains, SmcGains
from nhsmc_ros.core.laws.super_twisting import SuperTwistingGains
from nhsmc_ros.core.session import Mode, SessionPolicy, TrackingSession, Window
from nhsmc_ros.core.systems import NonholonomicSystem, ParameterError, make_system, with_output


class PointMass(NonholonomicSystem):
    """x'' = tau - d(t): the scalar double integrator (no constraint), z = x."""

    name = "point"
    coordinate_names = ("x",)
    output_names = ("x",)
    actuator_names = ("f",)

    def M(self, q):
        return np.eye(1)

    def C(self, q, qd):
        return np.zeros((1, 1))

    def E(self, q):
        return np.eye(1)

    def A(self, q):
        return np.zeros((0, 1))

    def R(self, q):
        return np.eye(1)

    def z(self, q):
        return np.asarray(q, float)[:1]

    def z_dot(self, q, qd):
        return np.asarray(qd, float)[:1]


def point_mass_run(gains: ControllerSettings, rate: float, duration: float = 6.0,
                   x0: float = 1.0) -> tuple[np.ndarray, np.ndarray, list]:
    """Sampled closed loop (zero-order hold) on x'' = tau - 2 sin 3t, integrated finely."""
    ctrl = TrackingController(PointMass(), gains)
    x, v, h = x0, 0.0, 1.0 / rate
    times, s, steps = [], [], []
    for k in range(int(duration * rate)):
        t = k * h
        step = ctrl.step(t, [x], [v], [0.0], [0.0], [0.0])
        times.append(t)
        s.append(step.s[0])
        steps.append(step)
        u, sub = float(step.tau[0]), 10
        for j in range(sub):  # RK4 of (x, v)' = (v, u - d(t))
            t0, hh = t + j * h / sub, h / sub

            def f(tt, xv):
                return np.array([xv[1], u - 2.0 * math.sin(3.0 * tt)])
            xv = np.array([x, v])
            k1 = f(t0, xv)
            k2 = f(t0 + hh / 2, xv + hh / 2 * k1)
            k3 = f(t0 + hh / 2, xv + hh / 2 * k2)
            k4 = f(t0 + hh, xv + hh * k3)
            x, v = xv + hh / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return np.array(times), np.abs(np.array(s)), steps


def pure_super_twisting(v_max: float = math.inf, **kw) -> ControllerSettings:
    """Only -k1 |s|^(1/2) sign(s) + v: Levant's rule k1 = 1.5 sqrt(L), k2 = 1.1 L and more for
    the disturbance's |d'| <= L = 6."""
    return ControllerSettings(SuperTwistingGains(k1=4.0, k2=8.0, linear_term=False,
                                                 robust_term=False, k=1.0, eta=0.0,
                                                 v_max=v_max), lambda_=1.0, **kw)


@pytest.mark.slow
def test_super_twisting_reaches_a_second_order_band_in_finite_time():
    """The sampled super-twisting algorithm keeps |s| = O(h^2) after a finite time (Levant
    1993), where the first-order sign law keeps only O(h): the band shrinks ~4x when the rate
    doubles, against 2x for sign."""
    bands, sign_bands = [], []
    for rate in (500.0, 1000.0, 2000.0):
        t, s, _ = point_mass_run(pure_super_twisting(), rate)
        bands.append(s[t >= 3.0].max())
        gains = ControllerSettings(SmcGains(k=1.0, k_d=4.0, eta=0.0), lambda_=1.0)
        t, s_sign, _ = point_mass_run(gains, rate)
        sign_bands.append(s_sign[t >= 3.0].max())
    assert bands[1] < 1e-4 and bands[1] < sign_bands[1] / 100.0, (bands, sign_bands)
    assert bands[0] / bands[2] > 8.0, bands  # ~16 for h^2
    assert 3.0 < sign_bands[0] / sign_bands[2] < 5.0, sign_bands  # ~4 for h
    t, s, _ = point_mass_run(pure_super_twisting(), 1000.0)
    last_outside = t[s >= 10.0 * bands[1]].max()
    assert last_outside < 2.0, last_outside  # from s(0) = 1: in the band by then, for good


def test_super_twisting_without_its_integral_does_not_reject_the_disturbance():
    gains = ControllerSettings(SuperTwistingGains(k1=4.0, k2=1e-9, linear_term=False,
                                                  robust_term=False, k=1.0, eta=0.0),
                               lambda_=1.0)
    t, s, _ = point_mass_run(gains, 1000.0)
    assert s[t >= 3.0].max() > 0.01  # the sqrt term alone leaves a band of ~(d/k1)^2


def test_the_integral_advances_with_the_time_between_samples_only():
    ctrl = TrackingController(PointMass(), pure_super_twisting())
    a = ctrl.step(0.0, [1.0], [0.0], [0.0], [0.0], [0.0])
    assert a.internal == (0.0,)  # v(0) = 0, its increment is applied at the next sample
    b = ctrl.step(0.01, [1.0], [0.0], [0.0], [0.0], [0.0])
    assert b.internal == pytest.approx((-8.0 * 0.01,))
    again = ctrl.step(0.01, [1.0], [0.0], [0.0], [0.0], [0.0])  # no time passed
    assert again.internal == b.internal
    late = ctrl.step(10.0, [1.0], [0.0], [0.0], [0.0], [0.0])  # a gap counts as MAX_DT
    assert late.internal == pytest.approx((b.internal[0] - 8.0 * 0.1,))
    ctrl.reset()
    assert ctrl.step(11.0, [1.0], [0.0], [0.0], [0.0], [0.0]).internal == (0.0,)
    assert ctrl.internal_names == ("v/1",)


def test_anti_windup_holds_the_integral_while_the_torque_limit_clips():
    clipped = pure_super_twisting(torque_limit=0.2)
    t, s, steps = point_mass_run(clipped, 1000.0, duration=2.0, x0=50.0)
    assert all(st.saturated for st in steps[:1500])  # far away: clipped the whole time
    assert max(abs(st.internal[0]) for st in steps) <= 8.0 * 0.001 + 1e-12
    bounded = pure_super_twisting(v_max=0.5)
    _, _, steps = point_mass_run(bounded, 1000.0, duration=2.0, x0=5.0)
    assert max(abs(st.internal[0]) for st in steps) <= 0.5


def adaptive_scenario(**params):
    return scenario_from_params({"controller.smc.eta_mode": "adaptive", **params})


def test_adaptive_estimates_grow_under_an_underestimated_bound():
    sc = adaptive_scenario(**{"controller.smc.adaptive.beta0": [0.0, 0.0, 0.0, 0.0],
                              "plant.disturbance.scale": 3.0})
    record = sc.simulate()
    beta = record.internal
    assert record.internal_names == ("beta_hat/1", "beta_hat/2", "beta_hat/3", "beta_hat/4")
    assert beta[0].tolist() == [0.0] * 4
    assert beta[-1, 3] > 0.2 and 0.0 < beta[100, 3] < beta[1000, 3] < beta[-1, 3] + 0.1
    m = sc.metrics(record)
    assert max(m["max_abs_e_after_settle"].values()) < 0.05


@pytest.mark.slow
def test_adaptive_estimates_stay_bounded_under_noise_and_leak_back():
    limits = [5.0, 5.0, 5.0, 50.0]
    sc = adaptive_scenario(**{"plant.noise.q_std": [0.001], "plant.noise.qd_std": [0.05],
                              "simulation.duration": 20.0})
    beta = sc.simulate().internal
    assert np.all(beta >= 0.0) and np.all(beta <= np.array(limits))
    assert beta[:, 3].max() < 10.0  # sigma-modification: noise alone does not ratchet it up
    late = beta[len(beta) // 2:, 3]
    assert late.max() - late.min() < 1.0  # settled, not drifting
    fast = adaptive_scenario(**{"controller.smc.adaptive.gamma": [50.0, 50.0, 50.0, 500.0],
                                "controller.smc.adaptive.beta_max": [1.0, 1.0, 1.0, 8.0]})
    assert fast.simulate().internal.max(axis=0).tolist() <= [1.0, 1.0, 1.0, 8.0]  # projection


def test_pid_by_hand():
    robot = make_system("wmr")
    gains = ControllerSettings(PidGains(kp=[40.0, 30.0], ki=[20.0, 10.0], kd=[10.0, 5.0],
                                        ff_velocity_scale=0.5))
    ctrl = TrackingController(robot, gains)
    q, qd = np.array([0.0, 0.1, 0.2]), np.array([-math.tan(0.2) * 0.3, 0.3, -0.4])
    zd, zd1 = np.array([0.0, 0.0]), np.array([4.0, 2.0])
    first = ctrl.step(0.0, q, qd, zd, zd1, np.zeros(2))
    e, ed = np.array([0.1, 0.2]), np.array([0.3, -0.4]) - zd1
    np.testing.assert_allclose(first.u, 0.5 * zd1 - [40, 30] * e - [10, 5] * ed)
    second = ctrl.step(0.1, q, qd, zd, zd1, np.zeros(2))
    np.testing.assert_allclose(second.internal, 0.1 * np.array([20.0, 10.0]) * e)
    np.testing.assert_allclose(robot.Ebar(q) @ second.tau, second.u)


def test_computed_torque_on_an_exact_model_tracks_without_error():
    """No disturbance, the model equal to the plant: computed torque linearises exactly."""
    sc = scenario_from_params({"controller.law": "computed_torque", "system.type": "diffdrive",
                               "plant.disturbance.type": "none",
                               "controller.torque_limit": [math.inf],
                               "simulation.duration": 6.0, "metrics.settle_s": 4.0})
    m = sc.metrics(sc.simulate())  # the initial error decays as exp(-4 t) (kp 40, kd 14)
    assert max(m["max_abs_e_after_settle"].values()) < 1e-3, m  # the hold's O(h) remains


def test_validation_names_the_parameter():
    robot = make_system("wmr")
    with pytest.raises(ParameterError, match="law must be one of"):
        laws.law("lqr")
    for gains, match in [
        (SuperTwistingGains(k1=[-1.0]), "super_twisting.k1"),
        (SuperTwistingGains(k2=[1.0, 2.0, 3.0]), "super_twisting.k2 needs 1 or 2"),
        (SmcGains(adaptive=AdaptiveGains(beta0=(9.0, 0, 0, 0))), "adaptive.beta0"),
        (SmcGains(adaptive=AdaptiveGains(sigma=math.nan)), "adaptive.sigma"),
        (PidGains(kd=[math.inf]), "pid.kd must be finite"),
    ]:
        with pytest.raises(ParameterError, match=match):
            TrackingController(robot, ControllerSettings(gains))
    with pytest.raises(ValueError, match="controller.law must be one of"):
        resolve({"controller.law": "lqr"})


def test_only_the_paper_law_has_the_fast_path_and_it_is_unchanged():
    robot = make_system("wmr")
    assert TrackingController(robot)._fast is not None
    for gains in (SuperTwistingGains(), SmcGains(eta_mode="adaptive"), PidGains()):
        assert TrackingController(robot, ControllerSettings(gains))._fast is None


@pytest.mark.parametrize("law,bound", [("super_twisting", 1e-3), ("pid", 0.2),
                                       ("computed_torque", 0.05)])
def test_every_law_tracks_the_look_ahead_figure_eight(law, bound):
    sc = scenario_from_params({"controller.law": law, "system.output": "lookahead",
                               "system.lookahead_distance": 0.5, "reference.type": "figure8",
                               "reference.radius": 2.0, "simulation.duration": 6.0,
                               "metrics.settle_s": 3.0})
    m = sc.metrics(sc.simulate())
    assert m["max_cross_track_after_settle"] < bound, m


def test_a_session_clears_the_integrals_on_activation_and_after_stale_input():
    ms = 1_000_000
    ctrl = TrackingController(with_output(make_system("wmr"), "lookahead", 0.5),
                                 ControllerSettings(SuperTwistingGains()))
    session = TrackingSession(ctrl, SessionPolicy(state_timeout=0.05))
    session.activate()
    t = (np.array([0.0, 5.0]) * 1e9).astype(np.int64)
    pos = np.array([[1.0, 1.0], [1.0, 1.0]])
    session.on_reference(Window(0, t, pos, np.zeros_like(pos), np.zeros_like(pos)), 0)
    q, qd = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
    for k in range(5):
        answer = session.on_state(k * ms, k * ms, q, qd)
    assert answer.step is not None and any(answer.step.internal)
    assert session.check_stale(200 * ms) is not None and session.mode is Mode.STALE_STATE
    back = session.on_state(201 * ms, 201 * ms, q, qd)
    assert back.step is not None and back.step.internal == (0.0, 0.0)
    assert any(session.on_state(202 * ms, 202 * ms, q, qd).step.internal)
    session.deactivate(203 * ms)
    session.activate()
    again = session.on_state(204 * ms, 204 * ms, q, qd)
    assert again.step is not None and again.step.internal == (0.0, 0.0)


def test_a_step_that_fails_does_not_feed_the_integrals():
    from nhsmc_ros.core.controller import NonFiniteInput

    ctrl = TrackingController(PointMass(), ControllerSettings(PidGains(), lambda_=1.0))
    ctrl.step(0.0, [0.1], [0.0], [0.0], [0.0], [0.0])
    with pytest.raises(NonFiniteInput), np.errstate(over="ignore"):
        ctrl.step(0.01, [1e308], [0.0], [0.0], [0.0], [0.0])  # e finite, the torque is not
    after = ctrl.step(0.02, [0.1], [0.0], [0.0], [0.0], [0.0])
    assert after.internal == pytest.approx((20.0 * 0.1 * 0.01,))  # only the first step's


def _hand_output_inertia(kind: str, output: str, b: float | None = None) -> float:
    """det(Mbar)^(1/p) from the robots' kinetic energy, independently of core/systems.py:
    the wmr's (m, I) on its paper outputs at theta = 0 and (m, I / b^2) at the look-ahead
    point; the diffdrive's body (m_t + 2 I_w / r^2 forward, I_axle + 2 I_w L^2 / r^2 in yaw)
    through the wheel Jacobian, or over b^2 at the look-ahead point."""
    if kind == "wmr":
        m, i = 0.5, 0.5
        return math.sqrt(m * i) if output == "paper" else math.sqrt(m * i) / b
    m_c, i_c, m_w, i_w, i_d, L, r, d = 10.0, 0.5, 0.5, 0.005, 0.0025, 0.2, 0.05, 0.05
    m_t = m_c + 2 * m_w
    i_axle = i_c + m_c * d * d + 2 * (i_d + m_w * L * L)
    if output == "lookahead":
        return math.sqrt((m_t + 2 * i_w / r ** 2) * (i_axle + 2 * i_w * L * L / r ** 2)) / b
    jac = np.array([[r / 2, r / 2], [r / (2 * L), -r / (2 * L)]])
    mbar = jac.T @ np.diag([m_t, i_axle]) @ jac + i_w * np.eye(2)
    return math.sqrt(np.linalg.det(mbar))


@pytest.mark.parametrize("kind,output,b", [("wmr", "paper", None), ("wmr", "lookahead", 0.5),
                                           ("diffdrive", "wheels", None),
                                           ("diffdrive", "lookahead", 0.2),
                                           ("diffdrive", "lookahead", 0.1)])
def test_the_output_inertia_is_the_robots_own_and_the_same_at_every_heading(kind, output, b):
    """mu = det(Mbar(0))^(1/p), as the kinetic energy gives it; the same at every heading and
    wheel angle except on the wmr's paper outputs, where y's inertia is m / cos^2 theta."""
    system = make_system(kind) if b is None else with_output(make_system(kind), output, b)
    mu = system.output_inertia()
    assert mu == pytest.approx(_hand_output_inertia(kind, output, b), rel=1e-12)
    for heading in (0.7, -2.5):
        q = np.zeros(system.n)
        q[2] = heading
        q[3:] = 1.3
        det = np.linalg.det(system.Mbar(q)) ** (1 / system.p)
        grows = 1.0 / abs(math.cos(heading)) if (kind, output) == ("wmr", "paper") else 1.0
        assert det == pytest.approx(mu * grows, rel=1e-9)


@pytest.mark.parametrize("gains", [SmcGains(), SmcGains(switching="tanh", eta_mode="adaptive"),
                                   SuperTwistingGains(), PidGains()],
                         ids=["smc", "adaptive", "super_twisting", "pid"])
@pytest.mark.parametrize("kind", ["wmr", "diffdrive"])
def test_acceleration_gains_answer_the_output_inertia_times_u(gains, kind):
    """With `gain_units: acceleration` u is mu times what the same gains give in force units,
    integral states included (they are accelerations: v of super-twisting, the PID's
    integral, beta_hat), on the wmr's scalar kernel and the general path alike."""
    system = make_system(kind)
    mu = system.output_inertia()
    force, accel = (TrackingController(system, ControllerSettings(gains, gain_units=units))
                    for units in ("force", "acceleration"))
    assert (force._fast is None) == (accel._fast is None)
    rng = np.random.default_rng(5)
    for k in range(4):
        q, qd = rng.normal(0.0, 0.3, system.n), rng.normal(0.0, 0.3, system.n)
        zd, zd1, zd2 = (rng.normal(0.0, 0.3, system.p) for _ in range(3))
        a, b = (c.step(0.01 * k, q, qd, zd, zd1, zd2) for c in (force, accel))
        np.testing.assert_allclose(b.u, mu * np.asarray(a.u), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(b.tau, mu * np.asarray(a.tau), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(b.internal, a.internal, rtol=1e-12, atol=1e-15)


def test_computed_torque_and_an_unknown_unit_are_not_scaled():
    """Computed torque's kp and kd are accelerations in either unit; another unit is refused
    naming the parameter."""
    robot = make_system("diffdrive")
    from nhsmc_ros.core.laws.computed_torque import ComputedTorqueGains
    steps = [TrackingController(robot, ControllerSettings(ComputedTorqueGains(), gain_units=u))
             .step(0.0, np.full(5, 0.1), np.full(5, 0.2), [0.3, 0.0], [0.0, 0.1], [0.0, 0.0])
             for u in ("force", "acceleration")]
    np.testing.assert_array_equal(steps[0].tau, steps[1].tau)
    with pytest.raises(ParameterError, match="gain_units must be one of"):
        TrackingController(robot, ControllerSettings(gain_units="newton"))
    with pytest.raises(ValueError, match="controller.gain_units must be one of"):
        resolve({"controller.gain_units": "newton"})
