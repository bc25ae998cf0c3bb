"""A hostile user's second look: no command deletes or replaces what it did not write (a sweep
folder's foreign files, an input named as an output), journals are checked, not believed, and
every bad input is one line with its exit code, never a traceback or a hang; SIGTERM leaves no
temporary file."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "test" / "helpers"))
from corruption import run_cli  # noqa: E402

BAG = ROOT / "bags" / "paper_demo.mcap"
SWEEP = {"name": "small", "base": "base.yaml", "params": {"simulation.duration": 0.3},
         "grid": {"plant.system.mass": [0.5, 1.0], "plant.disturbance.scale": [0.0, 1.0]},
         "metrics": ["max_abs_tau"]}


def _one_line(err: str) -> bool:
    return len([ln for ln in err.splitlines() if ln.strip()]) == 1


def _user_folder(folder: Path) -> dict[str, bytes]:
    """A folder as a user has it: a sweep file, its base file and files of their own."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "base.yaml").write_text("plant.system.inertia: 0.05\n")
    (folder / "s.yaml").write_text(yaml.safe_dump(SWEEP))
    (folder / "precious.txt").write_text("mine\n")
    (folder / "data.csv").write_text("a,b\n1,2\n")
    (folder / "notes").mkdir(exist_ok=True)
    (folder / "notes" / "n.md").write_text("# notes\n")
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in folder.rglob("*")
            if p.is_file()}


@pytest.mark.parametrize("flags", [[], ["--overwrite"], ["--plot"], ["--overwrite", "--plot"]],
                         ids=["plain", "overwrite", "plot", "overwrite-plot"])
def test_a_sweep_into_a_users_folder_touches_only_its_own_files(tmp_path, flags, monkeypatch):
    """--out the sweep file's own folder, twice (a rerun resumes or starts again): every
    file that was there stays as it was; the sweep's own files are there."""
    before = _user_folder(tmp_path)
    monkeypatch.chdir(tmp_path)
    for _ in range(2):
        code, out, err = run_cli(["sweep", "s.yaml", "--out", ".", "--workers", "0", "--quiet",
                                  *flags])
        assert code == 0, err
        after = {p.relative_to(tmp_path).as_posix(): p.read_bytes()
                 for p in tmp_path.rglob("*") if p.is_file()}
        assert {k: after.get(k) for k in before} == before
        assert {"runs.jsonl", "runs.csv", "summary.json"} <= set(after)
        assert ("--plot" in flags) == any(k.startswith("heatmap_") or k.startswith("hist_")
                                          for k in after)
    with open(tmp_path / "runs.csv", newline="") as fh:
        assert [r["run"] for r in csv.DictReader(fh)] == ["0", "1", "2", "3"]


def test_overwrite_replaces_a_previous_sweeps_files_and_nothing_else(tmp_path):
    before = _user_folder(tmp_path)
    out = tmp_path / "out"
    code, _, err = run_cli(["sweep", str(tmp_path / "s.yaml"), "--out", str(out), "--workers",
                            "0", "--quiet", "--plot"])
    assert code == 0, err
    (out / "mine.txt").write_text("keep")
    (out / "heatmap_notes.txt").write_text("keep too")
    (tmp_path / "s.yaml").write_text(yaml.safe_dump({**SWEEP, "grid": {
        "plant.system.mass": [2.0]}}))
    code, _, err = run_cli(["sweep", str(tmp_path / "s.yaml"), "--out", str(out), "--workers",
                            "0", "--quiet"])
    assert code == 2 and "another sweep" in err and _one_line(err)
    code, _, err = run_cli(["sweep", str(tmp_path / "s.yaml"), "--out", str(out), "--workers",
                            "0", "--quiet", "--overwrite"])
    assert code == 0, err
    assert (out / "mine.txt").read_text() == "keep"
    assert (out / "heatmap_notes.txt").read_text() == "keep too"
    assert not list(out.glob("heatmap_*.png"))  # the old sweep's figures went with it
    assert json.loads((out / "summary.json").read_text())["runs"] == 1
    assert {k: (tmp_path / k).read_bytes() for k in before if k != "s.yaml"} == {
        k: v for k, v in before.items() if k != "s.yaml"}


@pytest.mark.parametrize("name", ["summary.json", "runs.csv", "runs.jsonl"])
def test_a_folder_that_is_not_a_sweeps_is_never_written_over(tmp_path, name):
    """A file of a sweep's name in a folder without a sweep journal is the user's: refused
    under every flag, left as it was."""
    _user_folder(tmp_path)
    out = tmp_path / "results"
    out.mkdir()
    (out / name).write_text("the user's own\n")
    for flags in ([], ["--overwrite"]):
        code, _, err = run_cli(["sweep", str(tmp_path / "s.yaml"), "--out", str(out),
                                "--workers", "0", "--quiet", *flags])
        assert code == 2 and _one_line(err), err
        assert (out / name).read_text() == "the user's own\n"
        assert sorted(p.name for p in out.iterdir()) == [name]


def test_a_sweep_never_writes_over_its_own_input(tmp_path):
    _user_folder(tmp_path)
    (tmp_path / "summary.json").write_text(yaml.safe_dump(SWEEP))  # the sweep file itself
    code, _, err = run_cli(["sweep", str(tmp_path / "summary.json"), "--out", str(tmp_path),
                            "--workers", "0", "--quiet", "--overwrite"])
    assert code == 2 and "summary.json" in err and _one_line(err)
    assert yaml.safe_load((tmp_path / "summary.json").read_text()) == SWEEP


def _inputs(tmp_path: Path) -> dict[str, Path]:
    params = tmp_path / "p.yaml"
    params.write_text("simulation.duration: 0.2\n")
    laws = tmp_path / "laws.yaml"
    laws.write_bytes((ROOT / "config" / "suite" / "laws.yaml").read_bytes())
    bag = tmp_path / "bag.png"
    bag.write_bytes(BAG.read_bytes())
    (tmp_path / "link.png").symlink_to(bag)
    csvs = tmp_path / "csvs"
    csvs.mkdir()
    (csvs / "bag_tracking.csv").write_bytes(BAG.read_bytes())  # where bag.png's CSV goes
    return {"params": params, "laws": laws, "bag": bag, "other": csvs / "bag_tracking.csv"}


@pytest.mark.parametrize("argv", [
    ["simulate", "--params", "{params}", "--csv", "{params}"],
    ["simulate", "--params", "{params}", "--plot", "{params}"],
    ["model", "--params", "{params}", "--out", "{params}"],
    ["compare", "--laws-file", "{laws}", "--markdown", "{laws}", "--quiet"],
    ["analyze", "{bag}", "--plot", "{bag}"],
    ["analyze", "{bag}", "--plot", "{tmp}/link.png"],
    ["analyze", "{bag}", "--compare", "{other}", "--csv", "{tmp}/csvs"],
    ["demo", "--params", "{params}", "--out", "{params}", "--overwrite"],
    ["recover", "{bag}", "{tmp}/link.png", "--overwrite"],
], ids=["simulate-csv", "simulate-plot", "model", "compare", "analyze-plot", "analyze-link",
        "analyze-csv", "demo", "recover"])
def test_no_command_writes_over_its_input(tmp_path, argv):
    files = _inputs(tmp_path)
    before = {p: p.read_bytes() for p in files.values()}
    args = [a.format(tmp=tmp_path, **files) for a in argv]
    code, _, err = run_cli(args)
    assert code == 2 and _one_line(err), err
    assert {p: p.read_bytes() for p in files.values()} == before
    assert not [p for p in tmp_path.rglob(".*.part*")]


def _journal_rows(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()[1:] if line.strip()]


def test_an_edited_journal_is_checked_row_by_row(tmp_path):
    _user_folder(tmp_path)
    out = tmp_path / "out"
    code, _, err = run_cli(["sweep", str(tmp_path / "s.yaml"), "--out", str(out), "--workers",
                            "0", "--quiet"])
    assert code == 0, err
    journal = out / "runs.jsonl"
    header, *lines = journal.read_text().splitlines()
    row = json.loads(lines[0])
    forged = [dict(row, run=999), dict(row, run=-1), dict(row, run=True), dict(row, run=1),
              dict(row, run="0"), ["not", "a", "row"], dict(row)]
    journal.write_text("\n".join([header, *(json.dumps(f) for f in forged), *lines]) + "\n")
    code, out_text, err = run_cli(["sweep", str(tmp_path / "s.yaml"), "--out", str(out),
                                   "--workers", "0", "--json"])
    assert code == 0, err
    warnings = [ln for ln in err.splitlines() if "warning" in ln]
    assert len(warnings) == len(forged), err  # six forged rows, and run 0 then given twice
    summary = json.loads(out_text)
    assert summary["finished"] == summary["runs"] == 4
    with open(out / "runs.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["run"] for r in rows] == ["0", "1", "2", "3"]
    assert [float(r["plant.disturbance.scale"]) for r in rows] == [0.0, 0.0, 1.0, 1.0]
    assert [r["run"] for r in _journal_rows(journal)] == [0, 1, 2, 3]


@pytest.mark.parametrize("kind", ["fifo", "dev-zero", "directory"])
def test_a_journal_that_is_not_a_file_is_refused_at_once(tmp_path, kind):
    _user_folder(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    journal = out / "runs.jsonl"
    if kind == "fifo":
        os.mkfifo(journal)
    elif kind == "dev-zero":
        journal.symlink_to("/dev/zero")
    else:
        journal.mkdir()
    code, _, err = run_cli(["sweep", str(tmp_path / "s.yaml"), "--out", str(out), "--workers",
                            "0", "--quiet"], bound=20.0)
    assert code == 2 and "not a regular file" in err and _one_line(err), err


def _sweep_file(tmp_path: Path, body: dict) -> Path:
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump({"params": {"simulation.duration": 0.2}, **body}))
    return path


MC = {"plant.system.mass": {"relative": 0.1}}
BAD_SWEEPS = {
    "samples-true": {"monte_carlo": {"samples": True, "params": MC}},
    "seed-true": {"monte_carlo": {"samples": 2, "seed": True, "params": MC}},
    "samples-1e7": {"monte_carlo": {"samples": 10_000_000, "params": MC}},
    "grid-1e10": {"grid": {"plant.system.mass": {"start": 1, "stop": 2, "num": 100000},
                           "plant.system.inertia": {"start": 1, "stop": 2, "num": 100000}}},
    "num-true": {"grid": {"plant.system.mass": {"start": 1, "stop": 2, "num": True}}},
    "uniform-overflow": {"monte_carlo": {"samples": 2, "params": {
        "plant.system.mass": {"uniform": [-1.0e308, 1.0e308]}}}},
    "integers-1e30": {"monte_carlo": {"samples": 2, "params": {
        "plant.disturbance.seed": {"integers": [0, 1.0e30]}}}},
    "task-seconds-true": {"task_seconds": True, "grid": {"plant.system.mass": [1.0]}},
    "tolerance-true": {"grid": {"plant.system.mass": [1.0]},
                       "metrics": [{"name": "rms_e", "tolerance": True}]},
    "metric-nul": {"grid": {"plant.system.mass": [1.0]}, "metrics": [{"name": "a\0b"}]},
    "metric-misspelt": {"grid": {"plant.system.mass": [1.0]}, "metrics": ["rms_ee"]},
    "base-list": {"base": [1, 2], "grid": {"plant.system.mass": [1.0]}},
}


@pytest.mark.parametrize("name", list(BAD_SWEEPS))
def test_a_bad_sweep_is_one_line_and_exit_2_before_anything_is_built(tmp_path, name):
    path = _sweep_file(tmp_path, BAD_SWEEPS[name])
    t0 = time.monotonic()
    code, _, err = run_cli(["sweep", str(path), "--out", str(tmp_path / "out"), "--workers",
                            "0", "--plot", "--quiet"], bound=60.0)
    assert code == 2 and _one_line(err) and str(path) in err, (code, err)
    assert not (tmp_path / "out").exists()
    assert time.monotonic() - t0 < 60.0


def test_a_symlink_loop_as_an_input_or_output_is_one_line(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.symlink_to(b)
    b.symlink_to(a)
    sweep = tmp_path / "s.yaml"
    sweep.write_text(yaml.safe_dump({"base": "a", "grid": {"plant.system.mass": [1.0]}}))
    for argv in (["sweep", str(sweep), "--workers", "0", "--out", str(tmp_path / "o")],
                 ["recover", str(a), str(tmp_path / "x.mcap")],
                 ["recover", str(BAG), str(a)], ["analyze", str(a)],
                 ["simulate", "--params", str(a)]):
        code, _, err = run_cli(argv)
        assert code in (1, 2) and _one_line(err), (argv, code, err)


BAD_PARAMS = {
    "seed-negative": "plant.disturbance.seed: -1\n",
    "noise-seed-negative": "plant.noise.seed: -5\n",
    "bools-as-gains": "controller.smc.k: [true, true]\n",
    "string-as-number": 'controller.smc.eps0: "2"\n',
    "string-in-list": 'controller.lambda: ["2", 1]\n',
    "binary-as-number": "controller.smc.eps0: !!binary AAAA\n",
}


@pytest.mark.parametrize("name", list(BAD_PARAMS))
def test_a_value_that_is_not_a_number_or_out_of_range_is_refused(tmp_path, name):
    path = tmp_path / "p.yaml"
    path.write_text(BAD_PARAMS[name])
    code, _, err = run_cli(["simulate", "--params", str(path), "--duration", "0.1"])
    assert code == 2 and _one_line(err), err


def test_exponents_without_a_point_or_sign_are_numbers_as_in_ros(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text("simulation.duration: 2e-1\ncontroller.smc.k: [1e1, 1.0e1]\n")
    code, out, err = run_cli(["simulate", "--params", str(path), "--json"])
    assert code == 0, err
    assert json.loads(out)["duration_s"] == pytest.approx(0.2)


def test_a_disturbance_too_large_for_a_float_is_a_diverged_run_in_json(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text("plant.disturbance.type: random\nplant.disturbance.std: 1.0e308\n"
                    "simulation.duration: 0.5\n")
    code, out, err = run_cli(["simulate", "--params", str(path), "--json",
                              "--csv", str(tmp_path / "x.csv")])
    assert code == 0, err
    assert "diverged" in json.loads(out)["error"]
    assert "--csv" in err and not (tmp_path / "x.csv").exists()


def test_laws_and_scenarios_files_with_wrong_types_or_clashing_names(tmp_path):
    laws = tmp_path / "laws.yaml"
    laws.write_text("laws:\n  a: {params: {controller.law: smc}}\nrecommended: [a]\n"
                    "baseline: a\n")
    code, _, err = run_cli(["compare", "--laws-file", str(laws), "--quiet"])
    assert code == 2 and "recommended" in err and _one_line(err), err
    code, _, err = run_cli(["compare", "--laws", ",", "--quiet"])
    assert code == 2 and "--laws" in err and _one_line(err), err
    clash = tmp_path / "clash"
    clash.mkdir()
    for name in ("01_x.yaml", "02_x.yaml"):
        (clash / name).write_text("params: {simulation.duration: 0.1}\n")
    code, _, err = run_cli(["compare", "--scenarios-dir", str(clash), "--quiet"])
    assert code == 2 and "01_x.yaml" in err and "02_x.yaml" in err and _one_line(err), err
    listed = tmp_path / "listed"
    listed.mkdir()
    (listed / "01_y.yaml").write_text("params_file: [1, 2]\n")
    code, _, err = run_cli(["compare", "--scenarios-dir", str(listed), "--quiet"])
    assert code == 2 and "params_file" in err and _one_line(err), err


def test_replaying_an_empty_recording_is_a_failure_not_a_usage_error(tmp_path, ros_env):
    from nhsmc_ros.mcap_io.writer import BagWriter

    empty = tmp_path / "empty.mcap"
    BagWriter(empty).close()
    proc = subprocess.run([sys.executable, "-m", "nhsmc_ros.cli", "replay", str(empty)],
                          env=ros_env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1, proc.stderr
    assert "no message" in proc.stderr


def _terminated_when(argv: list[str], ready, seconds: float) -> subprocess.Popen:
    """`nhsmc argv` in a process of its own, sent SIGTERM once `ready()` (while it still
    runs: the test fails if it finished first); returns it ended."""
    proc = subprocess.Popen([sys.executable, "-m", "nhsmc_ros.cli", *argv],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONPATH": str(ROOT)})
    try:
        deadline = time.monotonic() + seconds
        while not ready() and proc.poll() is None:
            assert time.monotonic() < deadline, f"{argv[0]} never got there"
            time.sleep(0.01)
        assert proc.poll() is None, f"{argv[0]} finished before it could be terminated"
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc


def test_sigterm_during_recover_leaves_no_temporary_file(tmp_path):
    """Terminated while it writes (its temporary file exists), recover exits 143 and removes
    it; OUT is not created."""
    src = tmp_path / "big.mcap"
    src.write_bytes(BAG.read_bytes() * 6)  # six copies: seconds of work, all duplicates
    proc = _terminated_when(["recover", str(src), str(tmp_path / "out.mcap")],
                            lambda: list(tmp_path.glob(".out.*.part.mcap")), 60)
    assert proc.returncode == 143, proc.stderr.read()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["big.mcap"]


def test_sigterm_during_a_sweep_keeps_the_finished_rows_and_resumes(tmp_path):
    _user_folder(tmp_path)
    (tmp_path / "s.yaml").write_text(yaml.safe_dump({
        **SWEEP, "params": {"simulation.duration": 1.0, "plant.engine": "exact",
                            "plant.method": "constrained"},
        "grid": {"plant.system.mass": [0.5 + 0.05 * i for i in range(40)]},
        "metrics": ["max_abs_tau"],
        "task_seconds": 0.01}))
    out = tmp_path / "out"
    journal = out / "runs.jsonl"
    proc = _terminated_when(["sweep", str(tmp_path / "s.yaml"), "--out", str(out), "--workers",
                             "0", "--quiet"],
                            lambda: journal.exists() and journal.read_text().count("\n") >= 2,
                            120)
    assert proc.returncode == 143, proc.stderr.read()
    done = len(_journal_rows(journal))
    assert 1 <= done < 40
    assert not list(out.glob(".*.part*"))
    with open(out / "runs.csv", newline="") as fh:
        assert len(list(csv.DictReader(fh))) == done
    code, _, err = run_cli(["sweep", str(tmp_path / "s.yaml"), "--out", str(out),
                            "--workers", "0", "--quiet"], bound=300.0)
    assert code == 0, err
    assert len(_journal_rows(journal)) == 40
