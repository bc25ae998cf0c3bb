"""`nhsmc sweep` in this process: the sweep file, its runs, their rows (equal to simulate's
metrics), the tables read by independent readers, the summary, resuming and the figures."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import pytest
import yaml

from nhsmc_ros.cli import main
from nhsmc_ros.core.batch import run_one
from nhsmc_ros.core.config import scenario_from_params
from nhsmc_ros.core.errors import ConfigError
from nhsmc_ros.core.param_files import load_params_file
from nhsmc_ros.resources import package_file
from nhsmc_ros.sweep import load_sweep, run_sweep
from nhsmc_ros.sweep.spec import flat_row
from nhsmc_ros.sweep.table import JOURNAL

REPO = Path(__file__).resolve().parent.parent


def write(tmp_path: Path, data: dict, name: str = "s.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


GRID = {"name": "grid", "params": {"simulation.duration": 1.5, "metrics.settle_s": 0.5},
        "laws": ["sign", "super_twisting"],
        "grid": {"plant.system.mass": {"start": 0.3, "stop": 0.9, "num": 3},
                 "plant.disturbance.scale": [0.0, 4.0]},
        "metrics": [{"name": "max_abs_e_after_settle", "tolerance": 0.01},
                    "chattering_tv_per_s.wheel_1"]}


def test_grid_runs_in_order_with_the_laws_of_the_suite(tmp_path):
    sweep = load_sweep(write(tmp_path, GRID))
    runs = sweep.runs()
    assert len(runs) == 2 * 3 * 2
    assert sweep.axes == ["law", "plant.system.mass", "plant.disturbance.scale"]
    assert [r.labels for r in runs[:3]] == [
        {"law": "sign", "plant.system.mass": 0.3, "plant.disturbance.scale": 0.0},
        {"law": "sign", "plant.system.mass": 0.3, "plant.disturbance.scale": 4.0},
        {"law": "sign", "plant.system.mass": pytest.approx(0.6),
         "plant.disturbance.scale": 0.0}]
    st = runs[6].params
    shipped = load_params_file(package_file("config/super_twisting.yaml"))  # the suite's law
    assert st["controller.law"] == "super_twisting" and st["controller.gain_units"] == \
        "acceleration" and st["controller.smc.eps0"] == shipped["controller.smc.eps0"]
    assert runs[0].params["controller.smc.switching"] == "sign"
    assert (sweep.plot_x, sweep.plot_y) == ("plant.system.mass", "plant.disturbance.scale")


def test_rows_are_the_runs_metrics(tmp_path):
    """Every row is the metric object of simulate for that run's parameters (the batched
    path, checked against the scalar one)."""
    sweep = load_sweep(write(tmp_path, GRID))
    result = run_sweep(sweep, tmp_path / "out", workers=0)
    assert result.complete and len(result.rows) == 12
    for row in result.rows[::5]:
        run = sweep.runs()[row["run"]]
        want = flat_row(run_one(scenario_from_params(run.params)).metrics)
        for key, value in want.items():
            got = row[key]
            if isinstance(value, float):
                assert got == pytest.approx(value, rel=1e-9, abs=1e-12), key
            else:
                assert got == value, key
        assert {k: row[k] for k in run.labels} == run.labels
    summary = result.summary
    m = summary["metrics"]["max_abs_e_after_settle"]
    values = [max(r["max_abs_e_after_settle.y"], r["max_abs_e_after_settle.theta"])
              for r in result.rows]
    assert m["max"] == pytest.approx(max(values))
    assert m["within_tolerance"] == sum(v <= 0.01 for v in values)
    assert m["worst"]["run"] == values.index(max(values))
    assert set(summary["by_law"]) == {"sign", "super_twisting"}
    tv = summary["metrics"]["chattering_tv_per_s.wheel_1"]
    assert tv["max"] == pytest.approx(max(r["chattering_tv_per_s.wheel_1"]
                                          for r in result.rows))


def test_tables_read_by_independent_readers(tmp_path):
    out = tmp_path / "out"
    result = run_sweep(load_sweep(write(tmp_path, GRID)), out, workers=0)
    with open(out / "runs.csv", newline="") as fh:
        table = list(csv.DictReader(fh))
    assert [int(r["run"]) for r in table] == list(range(12))
    assert table[0]["law"] == "sign" and table[0]["error"] == ""
    assert float(table[3]["max_abs_e_after_settle.y"]) == result.rows[3][
        "max_abs_e_after_settle.y"]
    pq = pytest.importorskip("pyarrow.parquet")
    frame = pq.read_table(out / "runs.parquet").to_pydict()
    assert frame["run"] == list(range(12))
    assert frame["max_abs_e_after_settle.y"][3] == result.rows[3]["max_abs_e_after_settle.y"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["finished"] == 12 and summary["failed"] == 0


def test_monte_carlo_is_seeded_and_relative(tmp_path):
    spec = {"name": "mc", "params": {"simulation.duration": 0.5},
            "monte_carlo": {"samples": 50, "seed": 4, "params": {
                "plant.system.mass": {"relative": 0.4},
                "controller.smc.k": {"relative": 0.2},
                "plant.disturbance.type": {"choice": ["paper", "random"]},
                "plant.disturbance.seed": {"integers": [0, 1000]},
                "plant.system.inertia": {"normal": [0.5, 0.01]},
                "controller.smc.eta": {"log_uniform": [1.0, 10.0]}}}}
    a, b = (load_sweep(write(tmp_path, spec)).runs() for _ in range(2))
    assert [r.params for r in a] == [r.params for r in b]
    masses = [r.params["plant.system.mass"] for r in a]
    assert all(0.3 <= m <= 0.7 for m in masses) and len(set(masses)) == 50
    ks = [r.params["controller.smc.k"] for r in a]
    assert all(len(k) == 2 and 8.0 <= min(k) and max(k) <= 12.0 for k in ks)
    assert any(k[0] != k[1] for k in ks)
    assert {r.params["plant.disturbance.type"] for r in a} == {"paper", "random"}
    assert all(1.0 <= r.params["controller.smc.eta"] <= 10.0 for r in a)
    spec["monte_carlo"]["seed"] = 5
    c = load_sweep(write(tmp_path, spec)).runs()
    assert [r.params for r in c] != [r.params for r in a]


@pytest.mark.parametrize("change,message", [
    ({"grid": {"plant.system.mas": [1.0]}}, "unknown parameter 'plant.system.mas'"),
    ({"grid": {"plant.system.mass": [0.5, -1.0]}}, "plant.system.mass must be a positive"),
    ({"grid": {"plant.disturbance.type": ["paper", "gusts"]}}, "must be one of"),
    ({"laws": ["sign", "bang_bang"]}, "unknown law(s) ['bang_bang']"),
    ({"cases": {"a": {}}}, "give laws or cases, not both"),
    ({"speed": 1}, "unknown key(s) ['speed']"),
    ({"plot": {"x": "controller.law", "y": "plant.system.mass"}}, "numeric grid axis"),
    ({"monte_carlo": {"samples": 0, "params": {"plant.system.mass": {"relative": 0.1}}}},
     "samples must be an integer >= 1"),
    ({"monte_carlo": {"samples": 3, "params": {"plant.system.mass": {"gamma": [1, 2]}}}},
     "one of ('uniform'"),
    ({"monte_carlo": {"samples": 3, "params": {"plant.disturbance.scale": {"relative": 0.1}}},
      "grid": {"plant.disturbance.scale": [1.0]}}, "both on a grid axis and drawn"),
    ({"metrics": [{"name": "rms_e", "tolerance": "small"}]}, "tolerance must be a number"),
    ({"params": {"controller.smc.k": "ten"}}, "controller.smc.k must be a list of numbers"),
])
def test_a_bad_sweep_file_is_refused_with_its_reason(tmp_path, change, message):
    spec = {**GRID, **change}
    path = write(tmp_path, spec)
    with pytest.raises(ConfigError) as info:
        load_sweep(path)
    assert message in str(info.value) and str(path) in str(info.value)
    assert main(["sweep", str(path), "--workers", "0", "--out", str(tmp_path / "o")]) == 2
    assert not (tmp_path / "o").exists()


def test_a_run_that_fails_is_a_row_with_its_error(tmp_path):
    spec = {"name": "failing", "params": {"simulation.duration": 2.0},
            "grid": {"controller.smc.k": [10.0, 1e5], "plant.q0": [[0.0, 0.0, 0.0],
                                                                [0.0, 0.0, 1.5707963]],
                     "plant.qd0": [[0.0, 0.0, 0.0], [0.0, 1.0, 0.0]]},
            "metrics": [{"name": "max_abs_e_after_settle", "tolerance": 0.1}]}
    result = run_sweep(load_sweep(write(tmp_path, spec)), tmp_path / "out", workers=0)
    errors = [r.get("error") for r in result.rows]
    assert errors[0] is None and errors[1] is None  # q0 0 with qd0 0 or along y
    assert errors[2] is None and errors[3].startswith("invalid parameters")
    assert "violates the constraints" in errors[3]  # heading pi/2 and a speed along y
    assert all("not finite" in e for e in errors[4:7]) and errors[7].startswith("invalid")
    m = result.summary["metrics"]["max_abs_e_after_settle"]
    assert result.summary["failed"] == 5 and m["not_computed"] == 5
    assert m["within_tolerance_share"] == m["within_tolerance"] / 8 > 0


def test_a_rerun_resumes_and_gives_the_same_tables(tmp_path):
    """A journal cut mid-way (with a torn last line, as a killed write leaves it) is resumed:
    only the missing runs run, and the tables equal those of one uninterrupted sweep."""
    path = write(tmp_path, GRID)
    full = tmp_path / "full"
    run_sweep(load_sweep(path), full, workers=0)
    cut = tmp_path / "cut"
    cut.mkdir()
    lines = (full / JOURNAL).read_text().splitlines()
    (cut / JOURNAL).write_text("\n".join(lines[:6]) + "\n" + lines[6][:40])
    result = run_sweep(load_sweep(path), cut, workers=0)
    assert result.resumed == 5 and result.complete
    assert (cut / "runs.csv").read_bytes() == (full / "runs.csv").read_bytes()
    again = run_sweep(load_sweep(path), cut, workers=0)
    assert again.resumed == 12 and again.execution is None


def test_another_sweep_in_the_same_folder_is_refused(tmp_path):
    out = tmp_path / "out"
    run_sweep(load_sweep(write(tmp_path, GRID)), out, workers=0)
    other = write(tmp_path, {**GRID, "params": {"simulation.duration": 1.0}}, "other.yaml")
    with pytest.raises(ConfigError, match="another sweep"):
        run_sweep(load_sweep(other), out, workers=0)
    result = run_sweep(load_sweep(other), out, workers=0, overwrite=True)
    assert result.resumed == 0 and result.complete


def test_cli_plots_heatmaps_and_histograms(tmp_path, capsys):
    grid = write(tmp_path, GRID)
    assert main(["sweep", str(grid), "--workers", "0", "--out", str(tmp_path / "g"),
                 "--plot", "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "grid: 12 of 12 runs" in text and "law super_twisting" in text
    assert "within 0.01" in text
    for name in ("heatmap_max_abs_e_after_settle.png",
                 "heatmap_chattering_tv_per_s_wheel_1.png"):
        assert (tmp_path / "g" / name).read_bytes()[:4] == b"\x89PNG"
    mc = write(tmp_path, {"name": "mc", "params": {"simulation.duration": 1.0,
                                                    "metrics.settle_s": 0.5},
                          "laws": ["sign", "tanh"],
                          "monte_carlo": {"samples": 6, "seed": 1, "params": {
                              "plant.system.mass": {"relative": 0.4}}},
                          "metrics": [{"name": "rms_e", "tolerance": 0.01}]}, "mc.yaml")
    assert main(["sweep", str(mc), "--workers", "0", "--out", str(tmp_path / "m"), "--plot",
                 "--json", "--quiet"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["finished"] == 12 and set(summary["by_law"]) == {"sign", "tanh"}
    assert (tmp_path / "m" / "hist_rms_e.png").exists()
    assert not list((tmp_path / "m").glob("heatmap_*"))


def test_the_shipped_sweeps_load(tmp_path):
    files = sorted((REPO / "config" / "sweeps").glob("*.yaml"))
    assert len(files) >= 3
    for path in files:
        sweep = load_sweep(path)
        assert sweep.runs() and sweep.metrics
        scenario_from_params(sweep.runs()[-1].params)
        assert all(not math.isnan(m.tolerance) for m in sweep.metrics if m.tolerance)


def test_a_former_parameter_name_in_a_sweep_names_its_new_one(tmp_path):
    for data in ({**GRID, "grid": {"controller.k": [5.0, 10.0]}},
                 {**GRID, "params": {"controller.eps0": 0.3}}):
        with pytest.raises(ConfigError, match=r"unknown parameter 'controller\.(k|eps0)' "
                                              r"\(renamed parameter\(s\): controller\.(k|eps0) "
                                              r"is now controller\.smc\.(k|eps0)\)"):
            load_sweep(write(tmp_path, data))
