"""What the law takes for q and q' (core/estimator.py, controller.estimator.*), and the encoder
sensor that needs it (core/sensor.py: q_step, qd_difference)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nhsmc_ros.core.config import scenario_from_params
from nhsmc_ros.core.controller import ControllerSettings, NonFiniteInput, TrackingController
from nhsmc_ros.core.estimator import EstimatorSettings, VelocityEstimator
from nhsmc_ros.core.plant import Plant
from nhsmc_ros.core.sensor import Sensor, SensorModel
from nhsmc_ros.core.systems import make_system

DT = 1e-3
STEP = 2.0 * math.pi / 4096


def _run(estimator: VelocityEstimator, q_of, qd_of, noise, steps: int,
         tau=None) -> tuple[np.ndarray, np.ndarray]:
    """Estimates of q' and the truth over `steps` samples."""
    est, true = [], []
    for k in range(steps):
        t = k * DT
        q, qd = q_of(t), qd_of(t)
        est.append(estimator.update(t, q + noise(k), qd, tau)[1])
        true.append(qd)
    return np.array(est), np.array(true)


def test_kalman_on_noisy_positions_beats_differencing_by_far():
    """sin(2t) in 1 mm noise, positions only, no model: differencing at 1 kHz gives q' to
    about 1.4 (sqrt 2 sigma / dt); the filter to a few hundredths."""
    sysm = make_system("wmr")
    rng = np.random.default_rng(0)
    noise = rng.normal(0.0, 1e-3, (5000, 3))
    est = VelocityEstimator(EstimatorSettings("kalman", (1e-3,), (math.inf,), (20.0,), False),
                            sysm)
    q_of = lambda t: np.array([math.sin(2 * t), 0.5 * math.cos(t), t])  # noqa: E731
    qd_of = lambda t: np.array([2 * math.cos(2 * t), -0.5 * math.sin(t), 1.0])  # noqa: E731
    got, true = _run(est, q_of, qd_of, lambda k: noise[k], 5000)
    err = np.sqrt(np.mean((got[1000:] - true[1000:]) ** 2, axis=0))
    differenced = np.diff(np.array([q_of(k * DT) + noise[k] for k in range(5000)]), axis=0) / DT
    assert np.all(err < 0.1), err
    assert np.all(err < np.std(differenced[1000:] - true[1000:-1], axis=0) / 20.0)


def test_the_model_aided_filter_follows_a_torque_it_knows():
    """The diffdrive under a torque that switches at 2 Hz, which the filter is told: with the
    model, q' from 4096-tick encoders is within 2 % of its peak; without it (same noise
    figures), each switch leaves a lag several times larger."""
    sysm = make_system("diffdrive")

    def errors(model: bool) -> float:
        plant = Plant(sysm)
        est = VelocityEstimator(EstimatorSettings(
            "kalman", (1e-6,) * 3 + (STEP / math.sqrt(12),) * 2, (math.inf,), (1.0,), model),
            sysm)
        worst, peak, applied = 0.0, 0.0, None
        for k in range(3000):
            tau = np.array([0.3, -0.2]) * (1.0 if math.sin(4 * math.pi * k * DT) >= 0 else -1.0)
            q = plant.q.copy()
            q[3:] = np.round(q[3:] / STEP) * STEP
            _, qd_hat = est.update(k * DT, q, plant.qd, applied)  # the torque since k - 1
            applied = tau
            if k > 500:
                worst = max(worst, float(np.abs(qd_hat[3:] - plant.qd[3:]).max()))
                peak = max(peak, float(np.abs(plant.qd[3:]).max()))
            plant.step(k * DT, DT, tau)
        return worst / peak

    with_model, without = errors(True), errors(False)
    assert with_model < 0.02, with_model
    assert without > 5 * with_model, (with_model, without)


def test_levant_differentiator_converges_in_finite_time_and_degrades_as_sqrt_of_noise():
    """|q''| <= L: exact after a transient without noise (to the Euler step's O(L dt)); with a
    quantum eps the error is of the order sqrt(L eps) (Levant 1998)."""
    sysm = make_system("wmr")
    lipschitz = 2.0
    q_of = lambda t: np.array([math.sin(t), 0.0, 0.3 * t])  # noqa: E731
    qd_of = lambda t: np.array([math.cos(t), 0.0, 0.3])  # noqa: E731
    est = VelocityEstimator(EstimatorSettings("levant", lipschitz=(lipschitz,)), sysm)
    got, true = _run(est, q_of, qd_of, lambda k: 0.0, 6000)
    assert np.abs(got[3000:] - true[3000:]).max() < 20 * lipschitz * DT
    eps = 1e-3
    est.reset()
    quantised = lambda k: np.round(q_of(k * DT) / eps) * eps - q_of(k * DT)  # noqa: E731
    got, true = _run(est, q_of, qd_of, quantised, 6000)
    worst = np.abs(got[3000:] - true[3000:]).max()
    assert worst < 5 * math.sqrt(lipschitz * eps), worst


def test_a_repeated_time_gives_the_same_estimate_and_a_gap_or_reset_starts_again():
    sysm = make_system("wmr")
    est = VelocityEstimator(EstimatorSettings("kalman", model=False), sysm)
    q, qd = np.zeros(3), np.array([0.0, 1.0, 0.0])
    first = est.update(0.0, q, qd, None)
    assert first[1].tolist() == [0.0, 0.0, 0.0]  # positions only: starts at rest
    for k in range(1, 200):
        est.update(k * DT, q + qd * k * DT, qd, None)
    again = est.update(199 * DT, q + qd, qd, None)
    assert np.array_equal(again[0], est.update(199 * DT, q, qd, None)[0])
    assert again[1][1] > 0.5
    restart = est.update(199 * DT + 0.2, np.ones(3), qd, None)  # a gap > MAX_DT
    assert restart[0].tolist() == [1.0, 1.0, 1.0] and restart[1].tolist() == [0.0] * 3
    est.reset()
    assert est.update(5.0, np.full(3, 2.0), qd, None)[0].tolist() == [2.0] * 3


@pytest.mark.parametrize("params,match", [
    ({"controller.estimator.type": "kalman", "controller.estimator.q_std": [1e-3, 1e-3]},
     "controller.estimator.q_std needs 1 or 3 values"),
    ({"controller.estimator.type": "kalman", "controller.estimator.q_std": [0.0]},
     "controller.estimator.q_std must be > 0"),
    ({"controller.estimator.type": "kalman", "controller.estimator.qd_std": [0.1, math.inf, 1]},
     "controller.estimator.qd_std must be finite for every coordinate or inf"),
    ({"controller.estimator.type": "levant", "controller.estimator.lipschitz": [-1.0]},
     "controller.estimator.lipschitz must be > 0"),
    ({"controller.estimator.type": "luenberger"}, "controller.estimator.type must be one of"),
    ({"plant.noise.q_step": [-1.0]}, "plant.noise.q_step"),
])
def test_bad_estimator_and_encoder_parameters_are_refused_by_name(params, match):
    with pytest.raises(ValueError, match=match):
        scenario_from_params(params)


def test_the_controller_resets_continues_and_refuses_non_finite_input_through_its_estimator():
    sysm = make_system("wmr")
    gains = ControllerSettings(estimator=EstimatorSettings("kalman", (1e-3,), (1e-2,)))
    ctrl = TrackingController(sysm, gains)
    args = (np.zeros(2), np.zeros(2), np.zeros(2))
    for k in range(50):
        ctrl.step(k * DT, [0.0, 0.01 * k * DT, 0.0], [0.0, 0.01, 0.0], *args)
    assert ctrl.estimator is not None and ctrl.estimator._t == pytest.approx(49 * DT)
    other = TrackingController(sysm, gains)
    other.continue_from(ctrl)
    assert other.estimator._t == ctrl.estimator._t  # type: ignore[union-attr]
    with pytest.raises(NonFiniteInput, match="q' is not finite"):
        ctrl.step(0.05, [0.0, 0.0, 0.0], [0.0, math.nan, 0.0], *args)
    step = ctrl.step(0.051, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], *args)
    assert all(map(math.isfinite, step.tau))
    ctrl.reset()
    assert ctrl.estimator._t is None


def test_encoders_quantise_and_difference_as_a_drive_reports():
    model = SensorModel(q_step=(0.0, 0.0, 0.0, STEP, STEP), qd_difference=2)
    sensor = Sensor(model, 5, period=DT)
    rate = np.array([0.0, 0.0, 0.0, 3.0, -1.0])
    out = [sensor.measure(k, rate * k * DT, rate) for k in range(6)]
    for q, _ in out:
        assert np.allclose(q[3:] / STEP, np.round(q[3:] / STEP), atol=1e-9)
    assert out[0][1].tolist() == rate.tolist()  # nothing to difference yet: q' as measured
    q5, qd5 = out[5]
    assert np.allclose(qd5, (q5 - out[3][0]) / (2 * DT))
    assert sensor.measure(5, rate, rate)[1] is qd5  # the same stamp: the same measurement
    assert not model.exact and model.encoders


def test_the_encoders_scenario_meets_the_goal_with_the_estimator_and_misses_it_without():
    """The suite's `diffdrive_wheels/encoders` scenario (6 s): super-twisting against the sign
    law, both through the model-aided filter: error no worse, torque variation <= 5 %; on the
    differenced speeds themselves the super-twisting law's error is twice the sign law's or
    more and its torque varies several times as much as through the filter."""
    from nhsmc_ros.suite import TV_SHARE_GOAL, goal, load_laws, load_scenarios, run_cell

    laws, scenario = load_laws(), load_scenarios()["diffdrive_wheels/encoders"]
    picked = [laws.laws[laws.baseline], laws.laws[laws.recommended]]
    cells = [run_cell(scenario, law, 6.0) for law in picked]
    met = goal(cells, laws.recommended, laws.baseline)[scenario.name]
    assert met["met"] and met["tv_share"] <= TV_SHARE_GOAL, met
    bare = type(scenario)(scenario.name, "", {k: v for k, v in scenario.params.items()
                                              if not k.startswith("controller.estimator.")})
    cells = [run_cell(bare, law, 6.0) for law in picked]
    raw = goal(cells, laws.recommended, laws.baseline)[scenario.name]
    assert not raw["met"] and min(raw["rms_e"].values()) > 2.0, raw
    assert raw["tv_share"] > 4 * met["tv_share"], (raw, met)
