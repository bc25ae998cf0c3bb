"""`nhsmc simulate` as a user runs it: one JSON object, figures, CSV, one-line errors."""

import json
import subprocess
import sys

import pytest

CLI = [sys.executable, "-m", "nhsmc_ros.cli"]


def nhsmc(*args, timeout=120):
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=timeout)


def test_simulate_json_plot_csv(tmp_path):
    png, csv_path = tmp_path / "fig.png", tmp_path / "run.csv"
    proc = nhsmc("simulate", "--json", "--plot", str(png), "--csv", str(csv_path))
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads(proc.stdout)
    for key in ("reaching_time_s", "rms_e", "max_abs_e_after_settle",
                "max_abs_edot_after_settle", "max_abs_tau", "chattering_tv_per_s", "x_drift_end"):
        assert key in metrics
    assert metrics["reaching_time_s"] <= 0.3
    assert max(metrics["max_abs_e_after_settle"].values()) < 0.02
    assert png.stat().st_size > 20_000 and png.read_bytes()[:4] == b"\x89PNG"
    lines = csv_path.read_text().splitlines()
    assert lines[0].startswith("t,q_x,q_y,q_theta,") and len(lines) == 10_002
    assert lines[0].endswith(",tau_wheel_1,tau_wheel_2")


def test_simulate_diffdrive_with_params_file(tmp_path):
    params = tmp_path / "p.yaml"
    params.write_text("controller:\n  smc:\n    switching: tanh\nsimulation:\n  duration: 2.0\n")
    proc = nhsmc("simulate", "--system", "diffdrive", "--params", str(params), "--json",
                 "--rate", "500")
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads(proc.stdout)
    assert metrics["system"] == "diffdrive" and metrics["samples"] == 1001
    assert "phi_r" in metrics["rms_e"]


@pytest.mark.parametrize("args,needle", [
    (["simulate", "--duration", "abc"], "invalid float value"),
    (["simulate", "--system", "boat"], "invalid choice"),
    (["simulate", "--params", "/nonexistent.yaml"], "cannot read"),
    (["simulate", "--duration", "-1"], "simulation.duration must be >="),
    (["simulate", "--params", "BAD"], "not valid YAML"),
    (["simulate", "--params", "UNKNOWN"], "unknown parameter"),
])
def test_bad_arguments_one_line_exit_2(tmp_path, args, needle):
    bad = tmp_path / "bad.yaml"
    bad.write_text("controller: [1, 2\n")
    unknown = tmp_path / "unknown.yaml"
    unknown.write_text("controller:\n  gain: 3\n")
    args = [str(bad) if a == "BAD" else str(unknown) if a == "UNKNOWN" else a for a in args]
    proc = nhsmc(*args)
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert needle in proc.stderr
    assert "Traceback" not in proc.stderr


@pytest.mark.parametrize("name", ["wmr_figure8", "diffdrive_figure8"])
def test_planar_figure_eight_configs_track_the_path_to_a_centimetre(name):
    """The shipped look-ahead configurations (paper disturbance, 1 kHz): both x and y are
    regulated, the cross-track and final position errors stay below 1 cm after settling."""
    from nhsmc_ros.resources import package_file

    proc = nhsmc("simulate", "--params", str(package_file(f"config/{name}.yaml")), "--json")
    assert proc.returncode == 0, proc.stderr
    m = json.loads(proc.stdout)
    assert set(m["rms_e"]) == {"x", "y"}
    assert m["max_cross_track_after_settle"] < 0.01, m
    assert m["final_position_error"] < 0.01, m
    assert max(m["max_abs_e_after_settle"].values()) < 0.01, m  # x no longer drifts
    assert "x_drift_end" not in m
