"""A new law is one module: the law below, registered by this test file alone, runs in
`simulate`, in the batch and in the suite (docs/architecture.md, "Add a law")."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np
import pytest
from test_batch import check_equal

from nhsmc_ros.core import laws
from nhsmc_ros.core.batch import batch_key
from nhsmc_ros.core.config import scenario_from_params
from nhsmc_ros.core.param_table import resolve
from nhsmc_ros.core.errors import ConfigError
from nhsmc_ros.core.laws.base import Integrator, Law, LawInput, per_channel
from nhsmc_ros.core.specs import ParamSpec

# --- the new law: everything it needs, in one place -------------------------------------
_P = "controller.integral_sliding."


@dataclass(frozen=True)
class IntegralSlidingGains:
    k_s: Any = (8.0,)
    k_i: Any = (4.0,)

    def validated(self, p: int) -> "IntegralSlidingGains":
        return dataclasses.replace(self, k_s=per_channel(self.k_s, p, "integral_sliding.k_s",
                                                         positive=True),
                                   k_i=per_channel(self.k_i, p, "integral_sliding.k_i"))


class IntegralSliding(Law):
    """u = -k_s s - sigma, sigma' = k_i s: a PI on the sliding variable."""

    name = "integral_sliding"
    description = "PI on s (a test's own law)"
    gains_type = IntegralSlidingGains
    specs = (ParamSpec(_P + "k_s", [8.0], "integral_sliding: gain on s per output"),
             ParamSpec(_P + "k_i", [4.0], "integral_sliding: gain of sigma' = k_i s"))

    def __init__(self, gains: Sequence[IntegralSlidingGains], p: int) -> None:
        super().__init__(gains, p)
        self.k_s, self.k_i = self.column("k_s"), self.column("k_i")
        unbounded = np.full((p, self.runs), np.inf)
        self.sigma = Integrator("sigma", np.zeros((p, self.runs)), -unbounded, unbounded,
                                sign=-1.0)
        self.states = (self.sigma,)

    @classmethod
    def gains_from(cls, values: Mapping[str, Any]) -> IntegralSlidingGains:
        return IntegralSlidingGains(values[_P + "k_s"], values[_P + "k_i"])

    def step(self, x: LawInput) -> tuple[np.ndarray, float]:
        sigma = self.sigma.advance(x.t)
        self.sigma.rate(self.k_i * x.s)
        return -self.k_s * x.s - sigma, 0.0
# ------------------------------------------------------------------------------------------


@pytest.fixture
def registered():
    laws.register(IntegralSliding)
    try:
        yield IntegralSliding
    finally:
        laws.unregister(IntegralSliding.name)


def test_the_new_law_runs_in_simulate_with_its_parameters_and_state(registered):
    sc = scenario_from_params({"controller.law": "integral_sliding",
                               _P + "k_s": [10.0, 8.0], "simulation.duration": 6.0,
                               "metrics.settle_s": 3.0})
    record = sc.simulate()
    assert record.internal_names == ("sigma/1", "sigma/2")
    assert np.abs(record.internal[-1]).max() > 0.0
    m = sc.metrics(record)
    assert max(m["max_abs_e_after_settle"].values()) < 0.05, m
    with pytest.raises(ConfigError, match="integral_sliding.k_s must be > 0"):
        scenario_from_params({"controller.law": "integral_sliding", _P + "k_s": [0.0]})


def test_the_new_law_runs_in_the_batch_as_alone(registered):
    params = [{"controller.law": "integral_sliding", _P + "k_s": [k], _P + "k_i": [ki],
               "simulation.duration": 0.5, "plant.system.mass": mass}
              for k, ki, mass in ((8.0, 4.0, 0.5), (12.0, 1.0, 0.6), (6.0, 8.0, 0.4))]
    keys = {batch_key(scenario_from_params(p)) for p in params}
    assert len(keys) == 1 and None not in keys  # one batch of three runs
    out = check_equal(params)
    assert all(o.error is None for o in out)


def test_the_new_law_runs_in_the_suite(registered, tmp_path):
    from nhsmc_ros.suite import load_laws, load_scenarios, run_suite

    laws_file = tmp_path / "laws.yaml"
    laws_file.write_text(
        "recommended: integral_sliding\nbaseline: sign\nlaws:\n"
        "  sign: {description: law (14), params: {controller.law: smc}}\n"
        "  integral_sliding: {description: PI on s, params: {controller.law: integral_sliding,"
        " controller.integral_sliding.k_s: [10.0]}}\n")
    chosen = load_laws(laws_file)
    cells = run_suite(list(chosen.laws.values()), [load_scenarios()["wmr_paper/nominal"]],
                      duration=1.0)
    assert [c.law for c in cells] == ["sign", "integral_sliding"]
    assert all(c.row["finite"] for c in cells)


def test_without_registration_its_parameters_are_unknown():
    with pytest.raises(ConfigError, match="unknown parameter"):
        resolve({_P + "k_s": [1.0]})
    assert "integral_sliding" not in laws.names()
