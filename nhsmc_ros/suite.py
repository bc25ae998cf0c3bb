"""The scenario suite of `nhsmc compare`: every law of config/suite/laws.yaml on every
scenario of config/suite/scenarios/, offline, measured the same way, with the same gains
everywhere.

A scenario is a condition (model error, disturbance, noise, delay, rate, torque limit) on a
robot and output: the folder's robots.yaml names each robot by its parameter file, every other
*.yaml there is a condition, and the scenario `<robot>/<condition>` is the robot's parameters
with the condition's on top. A folder without robots.yaml holds whole scenarios, each with its
own params_file."""

from __future__ import annotations

import math
import multiprocessing
from concurrent.futures import ProcessPoolExecutor, as_completed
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
    """The laws to compare: each sets controller.* parameters only (its own, or a parameter
    file's of the package's config/ such as the recommended super_twisting.yaml)."""
    path = Path(path) if path else package_file("config/suite/laws.yaml")
    data = read_yaml(path)
    if not isinstance(data, Mapping) or not isinstance(data.get("laws"), Mapping):
        raise ConfigError(f"{path}: needs a mapping `laws`")
    laws = {str(name): _entry(str(name), spec, str(path), {"systems", "params_file"})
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


ROBOTS_FILE = "robots.yaml"


def scenario_files(folder: str | Path | None = None) -> list[Path]:
    """The files of a scenario folder (default: the package's), robots.yaml first, then the
    conditions in file-name order."""
    folder = Path(folder) if folder else package_file("config/suite/scenarios")
    return sorted(folder.glob("*.yaml"), key=lambda f: (f.name != ROBOTS_FILE, f.name))


def load_robots(folder: Path) -> dict[str, Entry] | None:
    """robots.yaml of a scenario folder: each robot and output by its parameter file (None
    without one)."""
    path = folder / ROBOTS_FILE
    if not path.is_file():
        return None
    data = read_yaml(path)
    if not isinstance(data, Mapping) or not isinstance(data.get("robots"), Mapping) or not \
            data["robots"]:
        raise ConfigError(f"{path}: needs a mapping `robots` of names to params_file")
    robots = {}
    for name, spec in data["robots"].items():
        if "/" in str(name) or not isinstance(spec, Mapping) or "params_file" not in spec:
            raise ConfigError(f"{path}: robot {name!r} needs a name without '/' and a "
                              "params_file")
        robots[str(name)] = _entry(str(name), spec, str(path), {"params_file"})
    return robots


def load_scenarios(folder: str | Path | None = None) -> dict[str, Entry]:
    """The scenarios: `<robot>/<condition>` for each robot of robots.yaml (in its order) and
    each condition it runs on (in file-name order), or the folder's whole scenarios without
    robots.yaml. A condition's name is its file's stem without the number."""
    folder = Path(folder) if folder else package_file("config/suite/scenarios")
    robots = load_robots(folder)
    conditions: dict[str, tuple[Path, Any]] = {}
    for path in scenario_files(folder):
        if path.name == ROBOTS_FILE:
            continue
        name = path.stem.split("_", 1)[1] if path.stem[:2].isdigit() else path.stem
        if name in conditions:
            raise ConfigError(f"{path} and {conditions[name][0]} both name the scenario "
                              f"{name!r} (a scenario's name is its file name without the "
                              "number)")
        conditions[name] = (path, read_yaml(path))
    if not conditions:
        raise ConfigError(f"no scenario (*.yaml) in {folder}")
    if robots is None:
        return {name: _scenario(name, data, path, None)[0]
                for name, (path, data) in conditions.items()}
    checked = {name: _scenario(name, data, path, robots)
               for name, (path, data) in conditions.items()}
    out: dict[str, Entry] = {}
    for robot_name, robot in robots.items():
        for name, (entry, on) in checked.items():
            if robot_name in on:
                out[f"{robot_name}/{name}"] = Entry(
                    f"{robot_name}/{name}", f"{robot.description}; {entry.description}",
                    {**robot.params, **entry.params, **entry.systems.get(robot_name, {})})
    return out


def _scenario(name: str, data: Any, path: Path, robots: Mapping[str, Entry] | None
              ) -> tuple[Entry, list[str]]:
    """A whole scenario (no `robots`) or a condition: its entry (a condition's per-robot
    parameters in `systems`) and the robots it runs on, checked: it names known robots and
    does not tune the controller."""
    on: list[Any] = []
    if robots is None:
        entry = _entry(name, data, str(path), {"params_file"})
    else:
        if not isinstance(data, Mapping) or not set(data) <= {"description", "params",
                                                              "robots", "only"}:
            raise ConfigError(f"{path}: condition {name} needs a mapping of description, "
                              f"params, robots (parameters per robot), only (the robots it "
                              f"runs on), got {data!r}")
        on = data.get("only") or list(robots)
        if not isinstance(on, list):
            raise ConfigError(f"{path}: only of {name} must list robots of robots.yaml, got "
                              f"{on!r}")
        entry = _entry(name, {"description": data.get("description", ""),
                              "params": data.get("params"), "systems": data.get("robots")},
                       str(path), {"systems"})
        unknown = sorted((set(entry.systems) | set(map(str, on))) - set(robots))
        if unknown:
            raise ConfigError(f"{path}: unknown robot(s) {unknown}; robots.yaml names "
                              f"{list(robots)}")
    entry.params.setdefault("metrics.settle_s", SETTLE_S)
    own = [*flatten((data.get("params") if isinstance(data, Mapping) else None) or {}),
           *(k for p in entry.systems.values() for k in p)]
    tuned = sorted(k for k in own if k.startswith("controller.")
                   and k != "controller.torque_limit"
                   and not k.startswith("controller.estimator."))
    if tuned:
        raise ConfigError(f"{path}: a scenario may not tune the controller ({tuned}); "
                          "only controller.torque_limit, an actuator's limit, and "
                          "controller.estimator.*, what its sensors need")
    return entry, [str(r) for r in on]


def select(available: Mapping[str, Entry], names: Sequence[str] | None, what: str
           ) -> list[Entry]:
    """The entries named, in the order named; a scenario may also be named by its robot
    (`diffdrive_lookahead`: all of its conditions) or its condition (`noise`: on every
    robot)."""
    if not names:
        return list(available.values())
    chosen: dict[str, Entry] = {}
    unknown = []
    for n in names:
        group = [k for k in available if k == n or n in k.split("/")]
        if not group:
            unknown.append(n)
        chosen.update((k, available[k]) for k in group)
    if unknown:
        groups = sorted({part for k in available if "/" in k for part in k.split("/")})
        raise ConfigError(f"unknown {what} {unknown}; choose from {list(available)}"
                          + (f" or a group of them: {groups}" if groups else ""))
    return list(chosen.values())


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
              progress: Callable[[int, int, Cell], None] | None = None, jobs: int = 1
              ) -> list[Cell]:
    """Every law on every scenario, in that order, on `jobs` processes; `progress` is told of
    each cell as it ends."""
    pairs = [(scenario, law) for scenario in scenarios for law in laws]
    if jobs <= 1 or len(pairs) <= 1:
        cells = []
        for scenario, law in pairs:
            cells.append(run_cell(scenario, law, duration))
            if progress is not None:
                progress(len(cells), len(pairs), cells[-1])
        return cells
    out: list[Cell | None] = [None] * len(pairs)
    context = multiprocessing.get_context("spawn")  # no state of this process in a worker
    with ProcessPoolExecutor(min(jobs, len(pairs)), mp_context=context) as pool:
        futures = {pool.submit(run_cell, scenario, law, duration): i
                   for i, (scenario, law) in enumerate(pairs)}
        for done, future in enumerate(as_completed(futures), 1):
            cell = out[futures[future]] = future.result()
            if progress is not None:
                progress(done, len(pairs), cell)
    return [c for c in out if c is not None]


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
    used = ("controller.law", "controller.gain_units", "controller.lambda",
            *laws.law(values["controller.law"]).used(values), "controller.torque_limit")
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
