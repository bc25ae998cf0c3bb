"""A sweep file: a base parameter set and the runs around it.

    name: paper mass x disturbance
    base: ../paper.yaml              # a parameter file (ROS or flat), relative to this file
    params: {simulation.duration: 10.0}   # on top of it, for every run
    laws: [sign, super_twisting]     # an axis of named laws (config/suite/laws.yaml) ...
    cases: {light: {...}, ...}       # ... or of named parameter sets
    grid:                            # axes, every combination
      plant.system.mass: {start: 0.25, stop: 2.0, num: 25}     # or {..., log: true}, a list
      plant.disturbance.scale: [0.0, 5.0, 10.0]
    monte_carlo:                     # and / or samples, drawn once from the seed
      samples: 1000
      seed: 1
      params:
        plant.system.mass: {relative: 0.4}     # base x U(0.6, 1.4), per entry of a list
        plant.disturbance.seed: {integers: [0, 1000000]}
        # {uniform: [lo, hi]}, {log_uniform: [lo, hi]}, {normal: [mean, std]}, {choice: [...]}
    metrics:                         # what the summary and the plots judge, first = main
      - {name: max_abs_e_after_settle, tolerance: 0.02}   # a group: its worst entry
      - {name: chattering_tv_per_s.wheel_1}
    plot: {x: plant.system.mass, y: plant.disturbance.scale}
    task_seconds: 1.0                # the work of one task

Runs are numbered in the order case x grid (last axis fastest) x sample. Every value is checked
against its parameter's spec before anything runs.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ..core.param_table import all_specs, renamed_message, resolve
from ..core.systems import SYSTEM_TYPE
from ..core.specs import check_value, flatten
from ..core.errors import ConfigError
from ..core.param_files import load_params_file, read_yaml

KEYS = {"name", "description", "base", "params", "laws", "cases", "grid", "monte_carlo",
        "metrics", "plot", "task_seconds"}
DISTRIBUTIONS = ("uniform", "log_uniform", "normal", "relative", "integers", "choice")
MAX_RUNS = 200_000
"""Runs of one sweep at most (counted before any is built): a run's parameters take about 3 KB
(200,000 runs: 0.6 GB, 6 s to expand); a larger study is several sweeps (or a coarser grid)."""
_INT64 = 2 ** 63
METRIC_NAME = re.compile(r"[A-Za-z0-9_]+(\.[A-Za-z0-9_]+)*")


def _integer(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


@dataclass(frozen=True)
class Metric:
    """A metric of the rows: `name` a metric (`reaching_time_s`), a group's entry
    (`rms_e.y`) or a group, judged by its worst entry; `tolerance`: runs within it are those
    whose value is <= tolerance."""

    name: str
    tolerance: float | None = None

    def value(self, row: Mapping[str, Any]) -> float:
        """The metric of one row; NaN for a failed run or a metric that was not computed."""
        if self.name in row:
            v = row[self.name]
            return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) \
                else math.nan
        prefix = self.name + "."
        values = [row[k] for k in row if k.startswith(prefix)]
        if not values or any(not isinstance(v, (int, float)) or v is None for v in values):
            return math.nan
        return float(max(abs(v) for v in values))

    def within(self, value: float) -> bool:
        return self.tolerance is not None and value == value and value <= self.tolerance


@dataclass(frozen=True)
class Run:
    """One run: its number, the values of the axes (row columns) and its parameters."""

    index: int
    labels: dict[str, Any]
    params: dict[str, Any]


@dataclass(frozen=True)
class Sweep:
    path: str
    name: str
    description: str
    base: dict[str, Any]
    kind: str
    case_axis: str | None
    cases: tuple[tuple[str, dict[str, Any]], ...]
    grid: tuple[tuple[str, tuple[Any, ...]], ...]
    samples: int
    seed: int
    draws: tuple[tuple[str, str, Any], ...]
    metrics: tuple[Metric, ...]
    plot_x: str | None
    plot_y: str | None
    task_seconds: float
    inputs: tuple[str, ...] = field(default=(), compare=False)
    """The files the sweep reads besides its own (the base file)."""
    _runs: list[Run] = field(default_factory=list, compare=False, repr=False)

    @property
    def axes(self) -> list[str]:
        """The row columns that name a run: the case axis, the grid axes, the drawn
        parameters."""
        return ([self.case_axis] if self.case_axis else []) + [n for n, _ in self.grid] + [
            n for n, _, _ in self.draws]

    @property
    def monte_carlo(self) -> bool:
        return self.samples > 0

    def runs(self) -> list[Run]:
        if not self._runs:
            self._runs.extend(self._expand())
        return self._runs

    def _expand(self) -> list[Run]:
        drawn = self._draw()
        out: list[Run] = []
        cases = self.cases or (("", {}),)
        for case, case_params in cases:
            for point in itertools.product(*(values for _, values in self.grid)):
                for sample in range(max(self.samples, 1)):
                    labels: dict[str, Any] = {self.case_axis: case} if self.case_axis else {}
                    labels.update((n, v) for (n, _), v in zip(self.grid, point))
                    labels.update((n, values[sample]) for n, values in drawn.items())
                    params = {**self.base, **case_params,
                              **{k: v for k, v in labels.items() if k != self.case_axis}}
                    out.append(Run(len(out), labels, params))
        return out

    def _draw(self) -> dict[str, list[Any]]:
        """Every drawn parameter's samples, parameter by parameter in file order."""
        rng = np.random.default_rng(self.seed)
        out: dict[str, list[Any]] = {}
        resolved = resolve(self.base, self.kind) if self.draws else {}
        for name, dist, args in self.draws:
            n = self.samples
            if dist == "uniform":
                vals: list[Any] = rng.uniform(args[0], args[1], n).tolist()
            elif dist == "log_uniform":
                vals = np.exp(rng.uniform(math.log(args[0]), math.log(args[1]), n)).tolist()
            elif dist == "normal":
                vals = rng.normal(args[0], args[1], n).tolist()
            elif dist == "integers":
                vals = rng.integers(int(args[0]), int(args[1]), n).tolist()
            elif dist == "choice":
                vals = [args[i] for i in rng.integers(0, len(args), n)]
            else:
                centre = resolved[name]
                if isinstance(centre, list):
                    factors = rng.uniform(1.0 - args, 1.0 + args, (n, len(centre)))
                    vals = [[c * f for c, f in zip(centre, row)] for row in factors.tolist()]
                else:
                    vals = (centre * rng.uniform(1.0 - args, 1.0 + args, n)).tolist()
            out[name] = vals
        return out

    def fingerprint(self) -> str:
        """A digest of every run's parameters and of the metrics: a rerun resumes only the
        same sweep."""
        text = json.dumps([[r.index, r.params] for r in self.runs()], sort_keys=True,
                          default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def load_sweep(path: str | Path) -> Sweep:
    """The sweep of a YAML file, every value checked (ConfigError naming what is wrong)."""
    path = Path(path)
    data = read_yaml(path)
    where = str(path)
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where}: a sweep file is a mapping ({sorted(KEYS)})")
    unknown = sorted(set(data) - KEYS)
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {unknown}; a sweep has {sorted(KEYS)}")
    base: dict[str, Any] = {}
    inputs: tuple[str, ...] = ()
    if data.get("base") is not None:
        if not isinstance(data["base"], str) or not data["base"].strip():
            raise ConfigError(f"{where}: base must be a parameter file's name, got "
                              f"{data['base']!r}")
        try:
            base_path = (path.parent / data["base"]).resolve()
        except (OSError, RuntimeError) as exc:
            raise ConfigError(f"{where}: base {data['base']}: {exc}") from None
        base.update(load_params_file(base_path))
        inputs = (str(base_path),)
    base.update(flatten(_mapping(data.get("params"), "params", where)))
    kind = str(base.get("system.type", SYSTEM_TYPE.default))
    specs = _specs(kind, where)
    _check(base, specs, where, "params")

    if data.get("laws") and data.get("cases"):
        raise ConfigError(f"{where}: give laws or cases, not both")
    case_axis: str | None = None
    cases: tuple[tuple[str, dict[str, Any]], ...] = ()
    if data.get("laws"):
        case_axis, cases = "law", _laws(data["laws"], kind, where)
    elif data.get("cases"):
        case_axis = "case"
        cases = tuple((str(name), flatten(_mapping(p, f"cases.{name}", where)))
                      for name, p in _mapping(data["cases"], "cases", where).items())
    for name, p in cases:
        _check(p, specs, where, f"{case_axis} {name}")

    grid = tuple((str(name), _values(name, spec, specs, where))
                 for name, spec in _mapping(data.get("grid"), "grid", where).items())
    mc = _mapping(data.get("monte_carlo"), "monte_carlo", where)
    samples = mc.get("samples", 0)
    if mc and not (_integer(samples) and 1 <= samples <= MAX_RUNS):
        raise ConfigError(f"{where}: monte_carlo.samples must be an integer >= 1 (at most "
                          f"{MAX_RUNS:,}), got {samples!r}")
    seed = mc.get("seed", 0)
    if not (_integer(seed) and 0 <= seed < _INT64):
        raise ConfigError(f"{where}: monte_carlo.seed must be an integer >= 0, got {seed!r}")
    count = max(len(cases), 1) * max(samples, 1) * math.prod(len(v) for _, v in grid)
    if count > MAX_RUNS:
        raise ConfigError(f"{where}: the sweep has {count:,} runs, more than the {MAX_RUNS:,} "
                          "one sweep may have: split it, or give coarser axes")
    draws = tuple(_draw(str(n), d, specs, base, kind, where)
                  for n, d in _mapping(mc.get("params"), "monte_carlo.params", where).items())
    if mc and not draws:
        raise ConfigError(f"{where}: monte_carlo needs params to draw")
    names = [n for n, _ in grid] + [n for n, _, _ in draws]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ConfigError(f"{where}: {twice} both on a grid axis and drawn")

    metrics = tuple(_metric(m, where) for m in data.get("metrics") or
                    [{"name": "max_abs_e_after_settle"}])
    plot = _mapping(data.get("plot"), "plot", where)
    numeric = [n for n, v in grid if all(isinstance(x, (int, float)) for x in v)]
    plot_x = plot.get("x", numeric[0] if len(numeric) >= 2 else None)
    plot_y = plot.get("y", numeric[1] if len(numeric) >= 2 else None)
    for axis in (plot_x, plot_y):
        if axis is not None and axis not in numeric:
            raise ConfigError(f"{where}: plot axis {axis!r} must be a numeric grid axis "
                              f"({numeric})")
    task_seconds = data.get("task_seconds", 1.0)
    if not (_number(task_seconds) and 0.0 < task_seconds <= 3600.0):
        raise ConfigError(f"{where}: task_seconds must be in (0, 3600], got {task_seconds!r}")
    sweep = Sweep(where, str(data.get("name", path.stem)), str(data.get("description", "")),
                  base, kind, case_axis, cases, grid, samples if mc else 0, seed, draws,
                  metrics, plot_x, plot_y, float(task_seconds), inputs)
    if not sweep.runs():
        raise ConfigError(f"{where}: the sweep has no run")
    _check_alone(sweep, where)
    _check_metrics(sweep, where)
    return sweep


def _check_metrics(sweep: Sweep, where: str) -> None:
    """Every metric names a column (or a group of columns) of the rows: a short run of each
    case, and of each value of an axis of names (an engine, an output), gives the columns."""
    from ..core.batch import run_one
    from ..core.config import scenario_from_params

    named = [(n, v) for n, values in sweep.grid for v in values if isinstance(v, str)]
    named += [(n, v) for n, how, args in sweep.draws if how == "choice" for v in args
              if isinstance(v, str)]
    names: set[str] = set()
    extras: list[dict[str, Any]] = [{}, *({n: v} for n, v in named)]
    for _, case in sweep.cases or (("", {}),):
        for extra in extras:
            params = {**sweep.base, **case, **extra}
            rate = float(resolve(params, sweep.kind)["simulation.rate"])
            try:
                sc = scenario_from_params({**params, "simulation.duration": 20.0 / rate,
                                           "metrics.settle_s": 0.0})
            except ConfigError:
                continue  # an impossible combination: its row's error
            names.update(flat_row(run_one(sc).metrics))
    groups = {n.rsplit(".", 1)[0] for n in names if "." in n}
    unknown = [m.name for m in sweep.metrics if m.name not in names | groups]
    if unknown:
        raise ConfigError(f"{where}: unknown metric(s) {unknown}; the rows have "
                          f"{sorted(names | groups)}")


def _check_alone(sweep: Sweep, where: str) -> None:
    """Each case, each grid value and each bound of a draw on the base is a valid scenario
    (a combination that is not is the error of its row)."""
    from ..core.config import scenario_from_params

    first = sweep.cases[0][1] if sweep.cases else {}
    trials = [(f"{sweep.case_axis} {name}", p) for name, p in sweep.cases] or [("params", {})]
    trials += [(f"grid {name} {v!r}", {**first, name: v}) for name, values in sweep.grid
               for v in values]
    trials += [(f"monte_carlo {name} {v!r}", {**first, name: v}) for name, how, args in
               sweep.draws if how in ("uniform", "log_uniform") for v in args]
    for what, params in trials:
        try:
            scenario_from_params({**sweep.base, **params})
        except ConfigError as exc:
            raise ConfigError(f"{where}: {what}: {exc}") from None


def _mapping(value: Any, name: str, where: str) -> Mapping[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ConfigError(f"{where}: {name} must be a mapping, got {value!r}")
    return value


def _specs(kind: str, where: str) -> dict[str, Any]:
    try:
        return all_specs(kind)
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None


def _renamed(name: str) -> str:
    said = renamed_message([name])
    return f" ({said})" if said else ""


def _check(params: Mapping[str, Any], specs: Mapping[str, Any], where: str, what: str) -> None:
    for name, value in params.items():
        if name == "system.type":
            continue
        if name not in specs:
            raise ConfigError(f"{where}: {what}: unknown parameter {name!r}{_renamed(name)}")
        try:
            check_value(specs[name], value)
        except ConfigError as exc:
            raise ConfigError(f"{where}: {what}: {exc}") from None


def _laws(names: Any, kind: str, where: str) -> tuple[tuple[str, dict[str, Any]], ...]:
    from ..suite import load_laws

    laws = load_laws().laws
    if not (isinstance(names, Sequence) and not isinstance(names, str)):
        raise ConfigError(f"{where}: laws must be a list of names from {sorted(laws)}")
    unknown = [n for n in names if n not in laws]
    if unknown:
        raise ConfigError(f"{where}: unknown law(s) {unknown}; choose from {sorted(laws)}")
    return tuple((str(n), laws[n].for_system(kind)) for n in names)


def _values(name: Any, spec: Any, specs: Mapping[str, Any], where: str) -> tuple[Any, ...]:
    name = str(name)
    if name not in specs or name == "system.type":
        raise ConfigError(f"{where}: grid: unknown parameter {name!r}{_renamed(name)}")
    if isinstance(spec, Mapping):
        if set(spec) - {"start", "stop", "num", "log"} or not {"start", "stop", "num"} <= set(
                spec):
            raise ConfigError(f"{where}: grid {name}: a range is {{start, stop, num[, log]}}, "
                              f"got {dict(spec)}")
        start, stop, num = spec["start"], spec["stop"], spec["num"]
        if not (_integer(num) and 1 <= num <= 100_000):
            raise ConfigError(f"{where}: grid {name}: num must be an integer in [1, 100000]")
        try:
            if spec.get("log"):
                values = np.geomspace(float(start), float(stop), num)
            else:
                values = np.linspace(float(start), float(stop), num)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"{where}: grid {name}: {exc}") from None
        out: tuple[Any, ...] = tuple(values.tolist())
    elif isinstance(spec, Sequence) and not isinstance(spec, str) and len(spec):
        out = tuple(spec)
    else:
        raise ConfigError(f"{where}: grid {name}: give a list of values or a range "
                          f"{{start, stop, num}}, got {spec!r}")
    for v in out:
        try:
            check_value(specs[name], v)
        except ConfigError as exc:
            raise ConfigError(f"{where}: grid: {exc}") from None
    return out


def _draw(name: str, dist: Any, specs: Mapping[str, Any], base: Mapping[str, Any], kind: str,
          where: str) -> tuple[str, str, Any]:
    if name not in specs or name == "system.type":
        raise ConfigError(f"{where}: monte_carlo: unknown parameter {name!r}{_renamed(name)}")
    if not (isinstance(dist, Mapping) and len(dist) == 1 and next(iter(dist)) in DISTRIBUTIONS):
        raise ConfigError(f"{where}: monte_carlo {name}: one of {DISTRIBUTIONS}, e.g. "
                          f"{{uniform: [lo, hi]}}, got {dist!r}")
    (how, args), = dist.items()
    if how == "relative":
        if not (_number(args) and 0.0 <= args < 1.0):
            raise ConfigError(f"{where}: monte_carlo {name}: relative is a fraction in [0, 1)")
        centre = resolve(base, kind)[name]
        if isinstance(centre, str) or (isinstance(centre, list) and not centre):
            raise ConfigError(f"{where}: monte_carlo {name}: relative needs a number or a "
                              f"list of numbers in the base, it is {centre!r}")
        return name, how, float(args)
    if how == "choice":
        if not (isinstance(args, Sequence) and not isinstance(args, str) and len(args)):
            raise ConfigError(f"{where}: monte_carlo {name}: choice needs a list of values")
        for v in args:
            _check({name: v}, specs, where, "monte_carlo")
        return name, how, tuple(args)
    if not (isinstance(args, Sequence) and len(args) == 2 and all(_number(a) for a in args)):
        raise ConfigError(f"{where}: monte_carlo {name}: {how} needs two finite numbers")
    lo, hi = float(args[0]), float(args[1])
    if how in ("uniform", "normal") and not math.isfinite(hi - lo if how == "uniform" else
                                                           lo + 8.0 * hi):
        raise ConfigError(f"{where}: monte_carlo {name}: {how} {[lo, hi]} spans more than a "
                          "float holds")
    if how == "integers" and not all(float(a).is_integer() and -_INT64 <= a < _INT64
                                     for a in args):
        raise ConfigError(f"{where}: monte_carlo {name}: integers needs two integers within "
                          f"+-2^63, got {list(args)}")
    if how in ("uniform", "log_uniform", "integers") and not lo < hi:
        raise ConfigError(f"{where}: monte_carlo {name}: {how} needs lo < hi")
    if how == "log_uniform" and lo <= 0.0:
        raise ConfigError(f"{where}: monte_carlo {name}: log_uniform needs lo > 0")
    if how == "normal" and hi < 0.0:
        raise ConfigError(f"{where}: monte_carlo {name}: normal needs std >= 0")
    if how in ("uniform", "log_uniform", "integers"):
        for v in (lo, hi - 1 if how == "integers" else hi):
            _check({name: int(v) if how == "integers" else v}, specs, where, "monte_carlo")
    return name, how, (lo, hi)


def _metric(spec: Any, where: str) -> Metric:
    if isinstance(spec, str):
        spec = {"name": spec}
    if not (isinstance(spec, Mapping) and set(spec) <= {"name", "tolerance"} and "name" in spec):
        raise ConfigError(f"{where}: a metric is {{name[, tolerance]}}, got {spec!r}")
    tol = spec.get("tolerance")
    if tol is not None and not _number(tol):
        raise ConfigError(f"{where}: metric {spec['name']}: tolerance must be a number")
    if not (isinstance(spec["name"], str) and METRIC_NAME.fullmatch(spec["name"])):
        raise ConfigError(f"{where}: a metric's name is a metric of the rows "
                          f"(e.g. max_abs_e_after_settle, rms_e.y), got {spec['name']!r}")
    return Metric(str(spec["name"]), None if tol is None else float(tol))


def flat_row(metrics: Mapping[str, Any] | None, prefix: str = "") -> dict[str, Any]:
    """A metric object as columns: nested groups as `group.entry`; numbers, booleans and
    None only (the reasons of `unavailable` and the system's name stay out)."""
    out: dict[str, Any] = {}
    for key, value in (metrics or {}).items():
        if key in ("unavailable", "system"):
            continue
        if isinstance(value, Mapping):
            out.update(flat_row(value, f"{prefix}{key}."))
        elif value is None or isinstance(value, (bool, int, float)):
            out[f"{prefix}{key}"] = value
    return out
