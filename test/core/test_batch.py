"""The batched closed loop equals the scalar `simulate` of each of its scenarios (core/batch.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nhsmc_ros.core import laws
from nhsmc_ros.core.batch import batch_key, run_one, run_scenarios, simulate_batch
from nhsmc_ros.core.config import scenario_from_params
from nhsmc_ros.core.errors import ConfigError
from nhsmc_ros.core.metrics import TrackingMetrics, compute_metrics

TOL = 1e-9
SERIES = ("q", "qd", "e", "e_dot", "s", "tau", "u", "eta", "internal")


def close(a, b, path="metrics"):
    """Metric objects equal: the same keys and None-ness, numbers to TOL (relative above 1)."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), (path, a, b)
        for key in a:
            close(a[key], b[key], f"{path}.{key}")
    elif isinstance(a, float) and isinstance(b, float):
        assert abs(a - b) <= TOL * max(1.0, abs(b)), (path, a, b)
    else:
        assert a == b, (path, a, b)


def check_equal(params_list):
    scenarios = [scenario_from_params(p) for p in params_list]
    batched = run_scenarios(scenarios, records=True)
    for params, sc, got in zip(params_list, scenarios, batched):
        want = run_one(scenario_from_params(params), record=True)
        assert (got.error is None) == (want.error is None), (params, got.error, want.error)
        if want.error:
            continue
        for name in SERIES:
            a, b = getattr(got.record, name), getattr(want.record, name)
            assert a.shape == b.shape, (name, a.shape, b.shape)
            scale = max(1.0, float(np.abs(b).max()) if b.size else 1.0)
            assert np.abs(a - b).max(initial=0.0) <= TOL * scale, (params, name)
        assert np.array_equal(got.record.saturated, want.record.saturated), params
        close(got.metrics, want.metrics)
    return batched


def _random_params(rng: np.random.Generator, kind: str, law: str, duration: float) -> dict:
    """A random scenario of system `kind` under `law`: model error, gains, disturbance,
    sometimes saturation, noise and delay."""
    mass = {"wmr": 0.5, "diffdrive": 10.0}[kind]
    p = {
        "system.type": kind, "controller.law": law, "simulation.duration": duration,
        "plant.system.mass": mass * rng.uniform(0.6, 1.4),
        "plant.system.inertia": 0.5 * rng.uniform(0.6, 1.4),
        "controller.lambda": [float(x) for x in rng.uniform(2.0, 6.0, 2)],
        "controller.smc.k": [float(x) for x in rng.uniform(3.0, 15.0, 2)],
        "controller.smc.k_d": [float(x) for x in rng.uniform(0.5, 3.0, 2)],
        "plant.disturbance.scale": float(rng.uniform(0.0, 2.0)),
    }
    if rng.random() < 0.5:
        p["controller.torque_limit"] = [float(rng.uniform(1.0, 4.0))]
    if rng.random() < 0.5:
        p["plant.noise.q_std"] = [float(rng.uniform(0.0, 1e-3))]
        p["plant.noise.qd_std"] = [float(rng.uniform(0.0, 1e-2))]
        p["plant.noise.seed"] = int(rng.integers(1000))
        p["plant.delay_samples"] = int(rng.integers(0, 4))
    p["controller.gain_units"] = str(rng.choice(["force", "acceleration"]))
    return p


@pytest.mark.parametrize("kind", ["wmr", "diffdrive"])
@pytest.mark.parametrize("law", ["smc", "super_twisting", "pid", "computed_torque"])
def test_random_scenarios_equal_scalar(kind, law):
    rng = np.random.default_rng([["wmr", "diffdrive"].index(kind),
                                 ["smc", "super_twisting", "pid", "computed_torque"].index(law)])
    params = [_random_params(rng, kind, law, 0.6) for _ in range(6)]
    out = check_equal(params)
    assert all(o.error is None for o in out)


@pytest.mark.parametrize("switching", ["sign", "saturation", "tanh"])
@pytest.mark.parametrize("eta_mode", ["constant", "lemma1", "adaptive"])
def test_law14_variants_equal_scalar(switching, eta_mode):
    rng = np.random.default_rng(7)
    params = []
    for i in range(3):
        p = _random_params(rng, "wmr", "smc", 0.5)
        p.update({"controller.smc.switching": switching, "controller.smc.eta_mode": eta_mode,
                  "controller.smc.bbar": [0.1, 0.2, 0.1, 1.0],
                  "controller.smc.boundary_layer": 0.05,
                  "controller.smc.eps_mode": "constant" if i == 2 else "exponential"})
        params.append(p)
    check_equal(params)


@pytest.mark.parametrize("kind,reference", [("wmr", "circle"), ("diffdrive", "figure8")])
def test_lookahead_outputs_equal_scalar(kind, reference):
    params = [{"system.type": kind, "system.output": "lookahead", "reference.type": reference,
               "simulation.duration": 1.5, "controller.law": law,
               "plant.system.mass": m, "metrics.settle_s": 0.5}
              for law in ("smc", "computed_torque") for m in ((0.4, 0.6) if kind == "wmr"
                                                             else (8.0, 12.0))]
    out = check_equal(params)
    assert all("max_cross_track_after_settle" in o.metrics for o in out)


@pytest.mark.parametrize("kind", ["none", "constant", "sinusoid", "random"])
def test_disturbances_equal_scalar(kind):
    params = [{"simulation.duration": 0.5, "plant.disturbance.type": kind,
               "plant.disturbance.value": [0.1, -0.2, 0.3], "plant.disturbance.amplitude":
               [0.2, 0.1, 0.3], "plant.disturbance.frequency": 1.0 + i,
               "plant.disturbance.seed": i, "plant.disturbance.std": 0.5,
               "plant.disturbance.scale": 0.5 + i} for i in range(3)]
    check_equal(params)


def test_substeps_and_rates_equal_scalar():
    check_equal([{"simulation.duration": 0.5, "plant.substeps": 3, "simulation.rate": rate}
                 for rate in (200.0, 500.0, 1000.0)])


def test_metrics_settle_and_threshold_per_run():
    check_equal([{"simulation.duration": 2.0, "metrics.settle_s": settle,
                  "metrics.threshold": thr} for settle, thr in ((0.5, 0.05), (1.5, 0.2),
                                                                (3.0, 0.01))])


def test_a_diverging_run_fails_alone():
    """A run whose loop is unstable stops with an error, as simulate's does; its batch mates
    are unaffected."""
    params = [{"simulation.duration": 2.0, "controller.smc.k": [k]} for k in (1e4, 10.0, 1e5)]
    out = check_equal(params)
    assert out[0].error and "not finite" in out[0].error
    assert out[2].error and "not finite" in out[2].error
    assert out[1].error is None and out[1].metrics is not None


def test_encoders_equal_scalar():
    """Quantised and differenced measurements, with noise and delay, per run in one batch."""
    params = [{"system.type": "diffdrive", "simulation.duration": 0.5,
               "plant.noise.q_step": [step], "plant.noise.qd_difference": 2,
               "plant.noise.q_std": [std], "plant.noise.seed": i, "plant.delay_samples": i}
              for i, (step, std) in enumerate(((1e-3, 0.0), (2.0 * math.pi / 4096, 1e-4),
                                               (0.0, 1e-3)))]
    keys = {batch_key(scenario_from_params(p)) for p in params}
    assert len(keys) == 1 and None not in keys
    check_equal(params)


def test_groups_and_scalar_fallback():
    """One call takes any mix: the MuJoCo-free non-default plant forms, a navigation
    reference and an estimator run alone with simulate, the others in batches by key."""
    params = [{"simulation.duration": 0.3}, {"simulation.duration": 0.3,
                                              "controller.law": "pid"},
              {"simulation.duration": 0.3, "plant.method": "constrained"},
              {"simulation.duration": 0.3, "reference.type": "navigation",
               "system.output": "lookahead"},
              {"simulation.duration": 0.3, "controller.estimator.type": "kalman"}]
    scenarios = [scenario_from_params(p) for p in params]
    assert batch_key(scenarios[0]) != batch_key(scenarios[1])
    assert all(batch_key(sc) is None for sc in scenarios[2:])
    check_equal(params)
    with pytest.raises(ConfigError, match="one batch key"):
        simulate_batch(scenarios[:2])


def perturbed_gains(rng: np.random.Generator, law: str) -> dict:
    """Every parameter of `law` (from the registry) drawn around its default: numbers times
    0.7-1.3 (each entry; inf stays inf), a choice or a switch drawn from its values."""
    out: dict = {}
    for spec in laws.law(law).specs:
        default = spec.default
        if isinstance(default, bool):
            out[spec.name] = bool(rng.random() < 0.5)
        elif isinstance(default, str):
            out[spec.name] = str(rng.choice(spec.choices))
        elif isinstance(default, list):
            out[spec.name] = [v if math.isinf(v) else v * float(rng.uniform(0.7, 1.3))
                              for v in default]
        else:
            out[spec.name] = default * float(rng.uniform(0.7, 1.3))
    return out


@pytest.mark.parametrize("kind", ["wmr", "diffdrive"])
@pytest.mark.parametrize("law", laws.names())
def test_every_field_of_every_law_batches_as_it_runs_alone(kind, law):
    """Each law of the registry with all of its parameters drawn at random: the batch (one
    group per shared choice) equals each run alone."""
    rng = np.random.default_rng([["wmr", "diffdrive"].index(kind), laws.names().index(law)])
    params = []
    for _ in range(8):
        p = {**_random_params(rng, kind, law, 0.4), **perturbed_gains(rng, law)}
        if p.get("controller.smc.eps_mode") == "exponential":
            p["controller.smc.eps_decay"] = max(p["controller.smc.eps_decay"], 0.05)
        params.append(p)
    out = check_equal(params)
    assert all(o.error is None for o in out)


def test_tracking_metrics_in_chunks_equal_one_pass():
    """TrackingMetrics fed in uneven chunks gives compute_metrics' numbers, for runs with
    their own thresholds and settle times and a torque axis of its own."""
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 3.0, 301)
    t_tau = np.sort(rng.uniform(0.0, 3.0, 250))
    e, ed, s = (rng.standard_normal((301, 2, 2)) * 0.1 for _ in range(3))  # (t, entry, run)
    tau = rng.standard_normal((250, 2, 2))
    e[200:, :, 1] = np.nan
    thr, settle = np.array([0.02, 0.05]), np.array([1.0, 0.5])
    acc = TrackingMetrics(2, thr, settle, ("y", "theta"), ("w1", "w2"))
    for lo, hi in ((0, 7), (7, 150), (150, 301)):
        acc.add_tracking(t[lo:hi], e[lo:hi], ed[lo:hi], s[lo:hi])
    for lo, hi in ((0, 1), (1, 90), (90, 250)):
        acc.add_torque(t_tau[lo:hi], tau[lo:hi])
    for i in range(2):
        want = compute_metrics(t, e[..., i], ed[..., i], s[..., i], tau[..., i], threshold=thr[i],
                               settle_s=settle[i], output_names=("y", "theta"),
                               actuator_names=("w1", "w2"), t_tau=t_tau)
        close(acc.result(i), want)
    assert acc.result(1)["diverged_at_s"] == pytest.approx(2.0)
    assert not math.isnan(acc.result(0)["rms_e"]["y"])
