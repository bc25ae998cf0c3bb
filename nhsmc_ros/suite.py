"""The scenario suite of `nhsmc compare`: every law of config/suite/laws.yaml on every
scenario of config/suite/scenarios/, offline, measured the same way, with the same gains
everywhere."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from .core import laws
from .core.config import scenario_from_params
from .core.param_table import resolve
from .core.specs import flatten
from .core.systems import SYSTEMS
from .core.errors import ConfigError
from .core.param_files import load_params_file, read_yaml
from .resources import package_file

TV_SHARE_GOAL = 0.05
"""The goal: the recommended law at most 5 % of the baseline's torque total variation."""

MAX_PLOT_POINTS = 2000

SETTLE_S = 3.0
"""metrics.settle_s of every scenario that does not set it: 12 time constants of the sliding
dynamics e' = -Lambda e (Lambda = 4), so that the after-settling figures measure tracking,
not the tail of the initial error, which is the same for every law once s = 0."""


@dataclass(frozen=True)
class Entry:
    """A law or a scenario: its name, one line of description and flat parameters."""

    name: str
    description: str
    params: dict[str, Any]
    systems: dict[str, dict[str, Any]] = field(default_factory=dict)
    """A law's parameters particular to one system type (on top of `params`)."""

    def for_system(self, kind: str) -> dict[str, Any]:
        return {**self.params, **self.systems.get(kind, {})}


@dataclass(frozen=True)
class Laws:
    laws: dict[str, Entry]
    recommended: str
    baseline: str


def _entry(name: str, data: Any, where: str, keys: set[str]) -> Entry:
    if not isinstance(data, Mapping) or not set(data) <= keys | {"description", "params"}:
        raise ConfigError(f"{where}: {name} needs a mapping of description, params"
                          f"{''.join(', ' + k for k in sorted(keys))}, got {data!r}")
    params: dict[str, Any] = {}
    if "params_file" in data:
        if not isinstance(data["params_file"], str) or not data["params_file"].strip():
            raise ConfigError(f"{where}: params_file of {name} must be a file name under the "
                              f"package's config/, got {data['params_file']!r}")
        params.update(load_params_file(package_file(f"config/{data['params_file']}")))
    extra = data.get("params") or {}
    if not isinstance(extra, Mapping):
        raise ConfigError(f"{where}: params of {name} must be a mapping")
    params.update(flatten(extra))
    systems = data.get("systems") or {}
    if not (isinstance(systems, Mapping) and all(isinstance(v, Mapping)
                                                 for v in systems.values())):
        raise ConfigError(f"{where}: systems of {name} must map a system type to parameters")
    return Entry(name, str(data.get("description", "")), params,
                 {str(k): flatten(v) for k, v in systems.items()})


def load_laws(path: str | Path | None = None) -> Laws:
    """The laws to compare: each sets controller.* parameters only."""
    path = Path(path) if path else package_file("config/suite/laws.yaml")
    data = read_yaml(path)
    if not isinstance(data, Mapping) or not isinstance(data.get("laws"), Mapping):
        raise ConfigError(f"{path}: needs a mapping `laws`")
    laws = {str(name): _entry(str(name), spec, str(path), {"systems"})
            for name, spec in data["laws"].items()}
    for law in laws.values():
        other = sorted(k for p in (law.params, *law.systems.values()) for k in p
                       if not k.startswith("controller."))
        if other:
            raise ConfigError(f"{path}: law {law.name} sets {other}: a law sets controller.* "
                              "parameters only")
    for key in ("recommended", "baseline"):
        if not isinstance(data.get(key), str) or data[key] not in laws:
            raise ConfigError(f"{path}: {key} must name one of the laws {sorted(laws)}, got "
                              f"{data.get(key)!r}")
    return Laws(laws, data["recommended"], data["baseline"])


def scenario_files(folder: str | Path | None = None) -> list[Path]:
    """The scenario files of a folder (default: the package's), in file-name order."""
    folder = Path(folder) if folder else package_file("config/suite/scenarios")
    return sorted(folder.glob("*.yaml"))


def load_scenarios(folder: str | Path | None = None) -> dict[str, Entry]:
    """The scenarios, in file-name order; a name is the file's stem without its number."""
    folder = Path(folder) if folder else package_file("config/suite/scenarios")
    out: dict[str, Entry] = {}
    files: dict[str, Path] = {}
    for path in scenario_files(folder):
        name = path.stem.split("_", 1)[1] if path.stem[:2].isdigit() else path.stem
        if name in files:
            raise ConfigError(f"{path} and {files[name]} both name the scenario {name!r} "
                              "(a scenario's name is its file name without the number)")
        files[name] = path
        data = read_yaml(path)
        entry = _entry(name, data, str(path), {"params_file"})
        entry.params.setdefault("metrics.settle_s", SETTLE_S)
        tuned = sorted(k for k in flatten(data.get("params") or {})
                       if k.startswith("controller.") and k != "controller.torque_limit"
                       and not k.startswith("controller.estimator."))
        if tuned:
            raise ConfigError(f"{path}: a scenario may not tune the controller ({tuned}); "
                              "only controller.torque_limit, an actuator's limit, and "
                              "controller.estimator.*, what its sensors need")
        out[name] = entry
    if not out:
        raise ConfigError(f"no scenario (*.yaml) in {folder}")
    return out


def select(available: Mapping[str, Entry], names: Sequence[str] | None, what: str
           ) -> list[Entry]:
    if not names:
        return list(available.values())
    unknown = [n for n in names if n not in available]
    if unknown:
        raise ConfigError(f"unknown {what} {unknown}; choose from {list(available)}")
    return [available[n] for n in names]


@dataclass
class Cell:
    """One law on one scenario: its row of the table and what its plots need."""

    scenario: str
    law: str
    row: dict[str, Any]
    series: dict[str, np.ndarray]


def run_cell(scenario: Entry, law: Entry, duration: float | None = None) -> Cell:
    params = {**scenario.params, **law.for_system(str(scenario.params.get("system.type",
                                                                          "wmr")))}
    if duration is not None:
        params["simulation.duration"] = duration
    sc = scenario_from_params(params)
    record = sc.simulate()
    metrics = sc.metrics(record)
    step = max(1, len(record.t) // MAX_PLOT_POINTS)
    tail = record.t >= record.t[-1] - 1.0  # the last second at full rate: the chattering
    series = {"t": record.t[::step], "e": record.e[::step], "t_tail": record.t[tail],
              "tau_tail": record.tau[tail]}
    return Cell(scenario.name, law.name, table_row(metrics), series)


def table_row(m: Mapping[str, Any]) -> dict[str, Any]:
    """The figures of one cell: per output for errors, worst actuator for torques."""
    def worst(d: Mapping[str, Any] | None) -> float | None:
        values = [v for v in (d or {}).values() if v is not None]
        return max(values) if values and len(values) == len(d or {}) else None
    return {
        "reaching_time_s": m["reaching_time_s"],
        "max_abs_e": m["max_abs_e_after_settle"],
        "rms_e": m["rms_e"],
        "max_abs_edot": m["max_abs_edot_after_settle"],
        "max_abs_tau": worst(m["max_abs_tau"]),
        "tv_per_s": worst(m["chattering_tv_per_s"]),
        "energy": sum(m["control_energy"].values()) if None not in m[
            "control_energy"].values() else None,
        "limit_hit": m.get("torque_limit_hit"),
        "finite": "diverged_at_s" not in m,
    }


def run_suite(laws: Sequence[Entry], scenarios: Sequence[Entry], duration: float | None = None,
              progress: Callable[[int, int, Cell], None] | None = None) -> list[Cell]:
    cells = []
    total = len(laws) * len(scenarios)
    for scenario in scenarios:
        for law in laws:
            cells.append(run_cell(scenario, law, duration))
            if progress is not None:
                progress(len(cells), total, cells[-1])
    return cells


def goal(cells: Sequence[Cell], recommended: str, baseline: str) -> dict[str, Any]:
    """Per scenario: the recommended law's max |e| and RMS e after settling over the
    baseline's (per output, <= 1 meets the goal) and its share of the baseline's torque total
    variation (<= TV_SHARE_GOAL)."""
    by = {(c.scenario, c.law): c.row for c in cells}
    out: dict[str, Any] = {}
    for scenario in dict.fromkeys(c.scenario for c in cells):
        rec, base = by.get((scenario, recommended)), by.get((scenario, baseline))
        if rec is None or base is None:
            continue
        ratios = {key: {z: _ratio(rec[key][z], base[key][z]) for z in base[key]}
                  for key in ("max_abs_e", "rms_e")}
        tv = _ratio(rec["tv_per_s"], base["tv_per_s"])
        met = all(r is not None and r <= 1.0 for d in ratios.values() for r in d.values()) \
            and tv is not None and tv <= TV_SHARE_GOAL
        out[scenario] = {**ratios, "tv_share": tv, "met": met}
    return out


def law_parameters(law: Entry, kind: str) -> dict[str, Any]:
    """Every controller.* value the law uses on system `kind` (Lambda, the torque limits and
    what its module says it reads; not the estimator, which the robot's sensors decide), ready
    for smc_node's section of a parameter file; limits that are off (inf, the default) are
    left out, as JSON has no infinity."""
    values = resolve({"system.type": kind, **law.for_system(kind)})
    used = ("controller.law", "controller.lambda", *laws.law(values["controller.law"]).used(
        values), "controller.torque_limit")
    return {k: values[k] for k in used if math.inf not in np.ravel(values[k]).tolist()}


def goal_summary(goal: Mapping[str, Any]) -> str:
    """One sentence: the goal of result_object()["goal"] and in how many scenarios it is met."""
    met = sum(g["met"] for g in goal["scenarios"].values())
    return (f"goal ({goal['recommended']} against {goal['baseline']}: max|e| and RMS e after "
            f"settling no worse per output, torque total variation at most "
            f"{goal['tv_share_goal']:.0%}): met in {met} of {len(goal['scenarios'])} scenarios")


def _ratio(a: float | None, b: float | None) -> float | None:
    if a is None or b is None or not (math.isfinite(a) and math.isfinite(b)) or b <= 0.0:
        return None
    return a / b


def _num(v: Any, width: int = 10) -> str:
    if v is None:
        return f"{'-':>{width}}"
    if isinstance(v, bool):
        return f"{'yes' if v else 'no':>{width}}"
    return f"{v:>{width}.3g}"


COLUMNS = (("reach s", "reaching_time_s"), ("max|e|", "max_abs_e"), ("rms e", "rms_e"),
           ("max|e'|", "max_abs_edot"), ("max|tau|", "max_abs_tau"), ("TV/s", "tv_per_s"),
           ("energy", "energy"), ("limit", "limit_hit"))


def _cell_text(value: Any) -> str:
    if isinstance(value, dict):
        return " / ".join(_num(v, 0).strip() for v in value.values())
    return _num(value, 0).strip()


def text_table(cells: Sequence[Cell]) -> str:
    """One table: a row per scenario and law; per-output figures joined by '/'."""
    head = ["scenario", "law", *(c for c, _ in COLUMNS)]
    rows = [[c.scenario, c.law, *(_cell_text(c.row[k]) for _, k in COLUMNS)] for c in cells]
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    lines = ["  ".join(h.ljust(w) if i < 2 else h.rjust(w) for i, (h, w) in
                       enumerate(zip(head, widths)))]
    lines += ["  ".join(v.ljust(w) if i < 2 else v.rjust(w) for i, (v, w) in
                        enumerate(zip(r, widths))) for r in rows]
    return "\n".join(lines)


def markdown_table(cells: Sequence[Cell]) -> str:
    head = ["scenario", "law", *(c for c, _ in COLUMNS)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join([c.scenario, c.law, *(_cell_text(c.row[k]) for _, k in COLUMNS)])
              + " |" for c in cells]
    return "\n".join(lines)


def result_object(cells: Sequence[Cell], laws: Laws, scenarios: Sequence[Entry]
                  ) -> dict[str, Any]:
    """`nhsmc compare --json`: the table, the goal and the recommended ROS parameters."""
    rec = laws.laws[laws.recommended]
    return {
        "laws": {n: law.description for n, law in laws.laws.items()},
        "scenarios": {s.name: s.description for s in scenarios},
        "table": [{"scenario": c.scenario, "law": c.law, **c.row} for c in cells],
        "goal": {"recommended": laws.recommended, "baseline": laws.baseline,
                 "tv_share_goal": TV_SHARE_GOAL,
                 "scenarios": goal(cells, laws.recommended, laws.baseline)},
        "recommended": {"law": rec.name, "description": rec.description,
                        "parameters": {kind: law_parameters(rec, kind) for kind in SYSTEMS}},
    }
