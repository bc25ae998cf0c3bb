"""`nhsmc compare`: the scenario suite in a reduced form (every law on every scenario for 4 s,
after-settling figures from 3 s), and its data files."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent


def compare(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "nhsmc_ros.cli", "compare", *args],
                          capture_output=True, text=True, timeout=300, cwd=cwd)


@pytest.fixture(scope="module")
def reduced(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("compare")
    proc = compare("--duration", "4", "--json", "--plot", str(tmp / "plots"), "--markdown",
                   str(tmp / "table.md"))
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout), tmp, proc.stderr


def test_every_law_on_every_scenario_is_finite_and_within_its_limits(reduced):
    from nhsmc_ros.suite import load_laws, load_scenarios

    result, _, progress = reduced
    laws, scenarios = load_laws(), load_scenarios()
    table = result["table"]
    assert [(r["scenario"], r["law"]) for r in table] == [
        (s, law) for s in scenarios for law in laws.laws]
    assert f"[{len(table)}/{len(table)}]" in progress
    for row in table:
        where = (row["scenario"], row["law"])
        assert row["finite"], where
        for key in ("max_abs_e", "rms_e", "max_abs_edot"):
            assert all(v is not None and math.isfinite(v) for v in row[key].values()), where
        assert row["tv_per_s"] is not None and row["energy"] > 0.0, where
        limit = scenarios[row["scenario"]].params.get("controller.torque_limit")
        if limit and math.isfinite(limit[0]):
            assert row["max_abs_tau"] <= limit[0] + 1e-12, where
            assert isinstance(row["limit_hit"], bool)
    assert set(result["goal"]["scenarios"]) == set(scenarios)


def test_the_goal_is_recomputed_from_the_table(reduced):
    """Per scenario, from the table's rows: the recommended law's max |e| and RMS e over the
    baseline's, each <= 1, and its torque total variation at most 5 % of the baseline's."""
    result, _, _ = reduced
    goal = result["goal"]
    rows = {(r["scenario"], r["law"]): r for r in result["table"]}
    assert goal["tv_share_goal"] == 0.05
    for scenario, got in goal["scenarios"].items():
        rec, base = rows[scenario, goal["recommended"]], rows[scenario, goal["baseline"]]
        met = True
        for key in ("max_abs_e", "rms_e"):
            for z, b in base[key].items():
                assert got[key][z] == pytest.approx(rec[key][z] / b, rel=1e-12), (scenario, key)
                met &= rec[key][z] <= b
        assert got["tv_share"] == pytest.approx(rec["tv_per_s"] / base["tv_per_s"], rel=1e-12)
        met &= rec["tv_per_s"] <= 0.05 * base["tv_per_s"]
        assert got["met"] is met, scenario


def test_the_recommended_parameters_select_the_law_in_a_ros_parameter_file(reduced, tmp_path):
    from nhsmc_ros.core.param_table import resolve
    from nhsmc_ros.core.controller import settings_of
    from nhsmc_ros.core.param_files import load_params_file

    result, _, _ = reduced
    rec = result["recommended"]
    assert rec["law"] == "super_twisting"
    for kind, params in rec["parameters"].items():
        assert params and all(k.startswith("controller.") for k in params)
        path = tmp_path / f"{kind}.yaml"
        nested: dict = {}
        for name, value in params.items():
            node = nested
            *parents, leaf = name.split(".")
            for part in parents:
                node = node.setdefault(part, {})
            node[leaf] = value
        path.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"system": {"type": kind}}},
                                        "/**/smc_node": {"ros__parameters": nested}}))
        values = resolve(load_params_file(path))  # the nodes' strict check
        assert settings_of(values).law.name == "super_twisting"


def test_plots_and_markdown_are_written(reduced):
    result, tmp, _ = reduced
    for name in ("errors.png", "torques.png"):
        assert (tmp / "plots" / name).read_bytes()[:4] == b"\x89PNG"
    md = (tmp / "table.md").read_text().splitlines()
    assert md[0].startswith("| scenario | law |") and len(md) == 2 + len(result["table"])


def test_a_subset_prints_one_table_and_the_goal():
    proc = compare("--duration", "3.5", "--laws", "sign,super_twisting", "--scenarios",
                   "wmr_paper/nominal,diffdrive_wheels/nominal", "--quiet", "--jobs", "1")
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    lines = proc.stdout.splitlines()
    assert lines[0].split()[:3] == ["scenario", "law", "reach"]
    assert sum(line.startswith(("wmr_paper/nominal ", "diffdrive_wheels/nominal "))
               for line in lines) == 4
    assert "goal (super_twisting against sign" in proc.stdout


@pytest.mark.parametrize("args,needle", [
    (["--laws", "sign,lqr"], "unknown law(s) ['lqr']"),
    (["--scenarios", "moon"], "unknown scenario(s) ['moon']"),
    (["--jobs", "0"], "--jobs must be at least 1"),
    (["--duration", "-1"], "--duration must be positive"),
])
def test_bad_arguments_are_refused_in_one_line(args, needle):
    proc = compare(*args)
    assert proc.returncode == 2 and needle in proc.stderr and "Traceback" not in proc.stderr


def test_a_scenario_that_tunes_the_controller_or_a_law_that_sets_the_plant_is_refused(
        tmp_path):
    scenarios = tmp_path / "scenarios"
    scenarios.mkdir()
    (scenarios / "01_tuned.yaml").write_text(
        "description: x\nparams_file: paper.yaml\nparams: {controller.smc.k: [50.0]}\n")
    proc = compare("--scenarios-dir", str(scenarios))
    assert proc.returncode == 2 and "may not tune the controller" in proc.stderr, proc.stderr
    laws = tmp_path / "laws.yaml"
    laws.write_text("recommended: a\nbaseline: a\nlaws:\n  a:\n    params: "
                    "{controller.law: smc, plant.system.mass: 2.0}\n")
    proc = compare("--laws-file", str(laws))
    assert proc.returncode == 2 and "controller.* parameters only" in proc.stderr, proc.stderr


@pytest.mark.parametrize("robot", ["wmr_paper", "wmr_lookahead", "diffdrive_wheels",
                                   "diffdrive_lookahead"])
def test_the_torque_limit_scenario_is_60_percent_of_the_robots_sign_law_peak(robot):
    from nhsmc_ros.suite import load_laws, load_scenarios, run_cell

    scenarios = load_scenarios()
    peak = run_cell(scenarios[f"{robot}/nominal"], load_laws().laws["sign"]).row["max_abs_tau"]
    limit = scenarios[f"{robot}/torque_limit"].params["controller.torque_limit"][0]
    assert limit == pytest.approx(0.6 * peak, abs=0.05), (limit, peak)


def test_a_condition_runs_on_each_robot_of_robots_yaml_with_its_own_parameters(tmp_path):
    """robots.yaml names robots by parameter file; a condition's params go on every robot (or
    on those of `only`), its `robots` entries on that robot alone; a scenario is named
    robot/condition and chosen by its name, its robot or its condition; an unknown robot, a
    key of no meaning and a condition that tunes the controller are refused by name."""
    from nhsmc_ros.core.errors import ConfigError
    from nhsmc_ros.suite import load_scenarios, select

    folder = tmp_path / "suite"
    folder.mkdir()
    (folder / "robots.yaml").write_text(
        "robots:\n  one: {description: first, params_file: paper.yaml}\n"
        "  two: {description: second, params_file: diffdrive.yaml}\n")
    (folder / "01_base.yaml").write_text("description: as is\n")
    (folder / "02_heavy.yaml").write_text(
        "description: heavier\nparams: {plant.disturbance.scale: 2.0}\n"
        "robots:\n  two: {plant.system.mass: 14.0}\n")
    (folder / "03_only.yaml").write_text("description: on two\nonly: [two]\n")
    scenarios = load_scenarios(folder)
    assert list(scenarios) == ["one/base", "one/heavy", "two/base", "two/heavy", "two/only"]
    heavy = scenarios["two/heavy"].params
    assert heavy["system.type"] == "diffdrive" and heavy["plant.system.mass"] == 14.0
    assert heavy["plant.disturbance.scale"] == 2.0 and heavy["metrics.settle_s"] == 3.0
    assert scenarios["one/heavy"].params["plant.system.mass"] == 0.5  # paper.yaml's
    assert scenarios["one/heavy"].description == "first; heavier"
    assert [e.name for e in select(scenarios, ["two", "one/base"], "scenario(s)")] == [
        "two/base", "two/heavy", "two/only", "one/base"]
    assert [e.name for e in select(scenarios, ["heavy"], "scenario(s)")] == [
        "one/heavy", "two/heavy"]
    for name, text, needle in [
        ("04_bad.yaml", "description: x\nrobots: {three: {plant.system.mass: 1.0}}\n",
         "unknown robot(s) ['three']"),
        ("04_bad.yaml", "description: x\nonly: [three]\n", "unknown robot(s) ['three']"),
        ("04_bad.yaml", "description: x\nparams_file: paper.yaml\n", "needs a mapping of"),
        ("04_bad.yaml", "description: x\nrobots: {one: {controller.smc.k: [1.0]}}\n",
         "may not tune the controller"),
    ]:
        (folder / name).write_text(text)
        with pytest.raises(ConfigError, match=re.escape(needle)):
            load_scenarios(folder)


def test_the_shipped_scenarios_and_laws_name_only_known_parameters():
    from nhsmc_ros.core.param_table import resolve
    from nhsmc_ros.suite import load_laws, load_scenarios

    laws = load_laws()
    for scenario in load_scenarios().values():
        kind = scenario.params.get("system.type", "wmr")
        for law in laws.laws.values():
            resolve({**scenario.params, **law.for_system(kind)})
    assert (ROOT / "config" / "suite" / "laws.yaml").is_file()


def test_simulate_takes_the_law(tmp_path):
    csv = tmp_path / "pid.csv"
    proc = subprocess.run([sys.executable, "-m", "nhsmc_ros.cli", "simulate", "--law", "pid",
                           "--duration", "2", "--csv", str(csv)], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    header = csv.read_text().splitlines()[0].split(",")
    assert "i_term_1" in header and "i_term_2" in header
    bad = subprocess.run([sys.executable, "-m", "nhsmc_ros.cli", "simulate", "--law", "lqr"],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "invalid choice: 'lqr'" in bad.stderr


MISSED = {  # docs/control.md, "Where the goal is missed": strict, so that a change is seen
    "mujoco_paper.yaml": "MuJoCo's wheeled robot with friction at |tau| <= 2 N m: the error is "
                         "9 times the sign law's",
    "mujoco_diffdrive.yaml": "MuJoCo's differential-drive robot: 5.7 % of the sign law's "
                             "torque variation",
}
SHIPPED = [pytest.param(p.name, marks=pytest.mark.xfail(strict=True, reason=MISSED[p.name]))
           if p.name in MISSED else p.name for p in sorted((ROOT / "config").glob("*.yaml"))
           if p.name != "super_twisting.yaml"]


def _figures(record, settle_s: float) -> tuple[np.ndarray, np.ndarray, float]:
    """max |e| and RMS e per output after settling and the worst actuator's torque total
    variation per second, from the record's series with numpy alone."""
    e = record.e[record.t - record.t[0] >= settle_s]
    tv = np.abs(np.diff(record.tau, axis=0)).sum(axis=0) / (record.t_tau[-1] - record.t_tau[0])
    return np.abs(e).max(axis=0), np.sqrt((e * e).mean(axis=0)), float(tv.max())


@pytest.mark.slow
@pytest.mark.parametrize("config", SHIPPED)
def test_config_super_twisting_over_each_shipped_config_meets_the_goal_against_its_sign_law(
        config):
    """config/super_twisting.yaml given after each shipped parameter file (as a second
    --params-file): its max |e| and RMS e after settling no worse than that file's own law
    (14) with sign switching, per output, at most 5 % of its torque variation; the figures
    from the series themselves, and the suite's row of the same run equal to them."""
    from nhsmc_ros.core.config import scenario_from_params
    from nhsmc_ros.core.param_files import load_params_file
    from nhsmc_ros.suite import TV_SHARE_GOAL, table_row

    base = {**load_params_file(ROOT / "config" / config), "simulation.duration": 8.0,
            "metrics.settle_s": 3.0}
    overlay = load_params_file(ROOT / "config" / "super_twisting.yaml")
    assert overlay and all(k.startswith("controller.") for k in overlay), overlay
    runs = {}
    for name, params in (("sign", {**base, "controller.law": "smc",
                                   "controller.smc.switching": "sign"}),
                         ("recommended", {**base, **overlay})):
        sc = scenario_from_params(params)
        record = sc.simulate()
        runs[name] = _figures(record, 3.0)
        row = table_row(sc.metrics(record))
        np.testing.assert_allclose(list(row["max_abs_e"].values()), runs[name][0], rtol=1e-9)
        np.testing.assert_allclose(list(row["rms_e"].values()), runs[name][1], rtol=1e-9)
        assert row["tv_per_s"] == pytest.approx(runs[name][2], rel=1e-9)
    (sign_max, sign_rms, sign_tv), (rec_max, rec_rms, rec_tv) = runs["sign"], runs["recommended"]
    assert np.all(rec_max <= sign_max) and np.all(rec_rms <= sign_rms), (runs, config)
    assert rec_tv <= TV_SHARE_GOAL * sign_tv, (rec_tv / sign_tv, config)


def test_config_super_twisting_is_the_recommendation():
    from nhsmc_ros.core.specs import flatten
    from nhsmc_ros.suite import law_parameters, load_laws

    laws = load_laws()
    recommended = law_parameters(laws.laws[laws.recommended], "wmr")
    data = yaml.safe_load((ROOT / "config" / "super_twisting.yaml").read_text())
    shipped = flatten(data["/**/smc_node"]["ros__parameters"]["controller"], "controller.")
    assert shipped and all(recommended[k] == v for k, v in shipped.items()), (shipped,
                                                                              recommended)


@pytest.mark.parametrize("extra", ["controller.smc.eta_mode: adaptive",
                                   "system.output: lookahead\ncontroller.law: super_twisting\n"
                                   "controller.smc.eta_mode: lemma1"])
def test_a_diverging_run_of_the_adaptive_and_planar_forms_gives_json_and_no_warning(
        extra, tmp_path):
    """The adaptive bound's regressor (it warned of overflows) and the look-ahead output's
    cross-track (it ended in an IndexError from the nearest-vertex search) on a diverging
    run: JSON, at most the CLI's own line that the run diverged."""
    params = tmp_path / "qd0.yaml"
    params.write_text(f"plant.qd0: [0, 1.0e300, 0]\n{extra}\n")
    proc = subprocess.run([sys.executable, "-m", "nhsmc_ros.cli", "simulate", "--params",
                           str(params), "--json", "--duration", "2"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "Warning" not in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
    out = json.loads(proc.stdout)
    assert "diverged" in out.get("error", "") or out["rms_e"]["y"] is None, out


@pytest.mark.parametrize("law", ["super_twisting", "pid", "computed_torque"])
def test_a_diverging_run_of_any_law_gives_json_and_no_warning(law, tmp_path):
    params = tmp_path / "qd0.yaml"
    params.write_text("plant.qd0: [0, 1.0e300, 0]\n")
    proc = subprocess.run([sys.executable, "-m", "nhsmc_ros.cli", "simulate", "--law", law,
                           "--params", str(params), "--json", "--duration", "2"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    assert json.loads(proc.stdout)["rms_e"]["y"] is None
