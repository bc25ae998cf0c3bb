"""Bad parameter files and command lines: one clear line and the documented exit code (2 for a
bad argument or file, 1 for a failure), never a traceback, a hang or a silent acceptance."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "test" / "helpers"))
from corruption import run_cli  # noqa: E402

BAG = ROOT / "bags" / "paper_demo.mcap"


def _laughs() -> str:
    lines = ["a0: &a0 [1]"]
    lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]" for i in range(1, 12)]
    return "\n".join(lines) + "\n"


BAD_FILES = {
    "typo_key": ("/**/smc_node:\n  ros__parameters:\n    controller: {kk: [1.0, 1.0]}\n",
                 "'controller.kk' is not a parameter of smc_node"),
    "typo_section_key": ("/**/smc_node:\n  ros__parameters:\n    controler: {k: [1, 1]}\n",
                         "'controler.k' is not a parameter of smc_node"),
    "typo_section": ("/**/smc_node:\n  ros__parameters: {}\n/**/smc_nod:\n"
                     "  ros__parameters: {}\n", "names no node of nhsmc_ros"),
    "list_section": ("/**/smc_node:\n  ros__parameters: [1, 2]\n/**/plant_node:\n"
                     "  ros__parameters: {}\n", "must hold one ros__parameters mapping"),
    "contradiction": ("/**/plant_node:\n  ros__parameters: {system: {type: wmr}}\n"
                      "/**/smc_node:\n  ros__parameters: {system: {type: diffdrive}}\n",
                      "contradicts 'wmr' of plant_node"),
    "output_contradiction": ("/**/smc_node:\n  ros__parameters: {system: {output: lookahead}}\n"
                             "/**/reference_node:\n  ros__parameters: {}\n",
                             "system.output 'paper' of reference_node contradicts 'lookahead'"),
    "lookahead_on_plant": ("/**/plant_node:\n  ros__parameters:\n    system: {output: lookahead}"
                           "\n", "'system.output' is not a parameter of plant_node"),
    "bad_output": ("system.output: lookahed\n", "system.output must be one of"),
    "bad_lookahead": ("system.output: lookahead\nsystem.lookahead_distance: 0.0\n",
                      "system.lookahead_distance must be >="),
    "bad_node_value": ("/**/plant_node:\n  ros__parameters: {rate: -5.0}\n", "rate must be >="),
    "duplicate_key": ("controller.smc.k: [1, 1]\ncontroller.smc.k: [2, 2]\n", "given twice"),
    "duplicate_nested": ("controller:\n  smc:\n    k: [1, 1]\n    k: [2, 2]\n",
                         "given twice"),
    "unknown_flat": ("controller.kk: [1, 1]\n", "unknown parameter(s) ['controller.kk']"),
    "billion_laughs": (_laughs(), "expands to more than"),
    "recursive_alias": ("a: &a [*a]\n", "refers to itself"),
    "deep": ("x: " + "[" * 3000 + "]" * 3000 + "\n", "nest"),
    "deep_block": ("".join("  " * i + f"k{i}:\n" for i in range(200)) + "  " * 200 + "1\n",
                   "nests deeper than"),
    "huge_list": ("controller.smc.k: [" + ",".join(["1"] * 600_000) + "]\n", "at most"),
    "long_list": ("controller.smc.k: [" + ",".join(["1"] * 20_000) + "]\n",
                  "controller.smc.k has 20000 entries, at most 10000"),
    "inf_amplitude": ("reference.type: sinusoid\nreference.amplitude: [.inf, 1.0]\n",
                      "reference.amplitude must be finite"),
    "nan_gain": ("controller.smc.k: [.nan, 1.0]\n", "must not contain NaN"),
    "not_mapping": ("[1, 2, 3]\n", "top level must be a mapping"),
    "invalid": ("controller: {k: [1, 2\n", "is not valid YAML"),
}


@pytest.mark.parametrize("name", sorted(BAD_FILES))
def test_bad_parameter_file_is_one_clear_line(name, tmp_path):
    text, needle = BAD_FILES[name]
    path = tmp_path / f"{name}.yaml"
    path.write_text(text)
    code, out, err = run_cli(["simulate", "--duration", "0.1", "--params", str(path)], 20.0)
    assert code == 2, (code, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("nhsmc: "), err
    assert needle in err and len(err) < 400, err
    assert out == ""


def test_a_params_fifo_or_directory_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "p.yaml"
    os.mkfifo(fifo)
    for path in (fifo, tmp_path):
        code, _, err = run_cli(["simulate", "--params", str(path)], 10.0)
        assert code == 2 and "not a regular file" in err, err


def test_the_shipped_parameter_files_pass_the_strict_check():
    for path in sorted((ROOT / "config").glob("*.yaml")):
        code, out, err = run_cli(["simulate", "--duration", "0.2", "--json", "--params",
                                  str(path)])
        assert code == 0 and err == "", err


def _strict_json(text: str) -> dict:
    def refuse(token: str) -> None:
        raise AssertionError(f"{token} is not JSON")
    return json.loads(text, parse_constant=refuse)


def test_a_diverging_run_gives_strict_json_with_reasons(tmp_path):
    path = tmp_path / "qd0.yaml"
    path.write_text("plant.qd0: [0, 1.0e300, 0]\n")
    code, out, err = run_cli(["simulate", "--json", "--params", str(path)])
    assert code == 0 and err == "", err
    m = _strict_json(out)
    assert m["rms_e"]["y"] is None and "diverged" in m["unavailable"]["rms_e"]


def test_a_run_shorter_than_settle_has_no_after_settle_metrics():
    code, out, err = run_cli(["simulate", "--json", "--duration", "0.5"])
    assert code == 0, err
    m = _strict_json(out)
    for key in ("rms_e", "max_abs_e_after_settle", "max_abs_edot_after_settle"):
        assert set(m[key].values()) == {None}
        assert "settle_s" in m["unavailable"][key]
    assert m["reaching_time_s"] is not None


@pytest.mark.parametrize("argv,code,needle", [
    (["simulate", "--rate", "1e9"], 2, "simulation.rate must be <="),
    (["simulate", "--rate", "200000", "--duration", "100"], 2, "control periods, at most"),
    (["simulate", "--duration", "-1"], 2, "simulation.duration must be >="),
    (["simulate", "--system", "tank"], 2, "invalid choice"),
    (["simulate", "--duration", "0.1", "--csv", "/dev/full"], 1,
     "cannot write /dev/full: No space left on device"),
    (["simulate", "--duration", "0.1", "--plot", "figures"], 2, "ending in .png"),
    (["analyze", str(BAG), "--params", str(ROOT / "config" / "diffdrive.yaml")], 1,
     "not the ['x', 'y', 'theta', 'phi_r', 'phi_l'] of system 'diffdrive'"),
    (["analyze", "/nonexistent/bag.mcap"], 1, "/nonexistent/bag.mcap"),
    (["recover", "/dev/zero", "/tmp/never.mcap"], 1, "not a regular file"),
])
def test_bad_command_line_is_one_clear_line(argv, code, needle):
    got, out, err = run_cli(argv, 30.0)
    assert got == code, (got, err)
    assert len(err.strip().splitlines()) == 1 and needle in err, err


def test_a_directory_as_an_output_is_refused_and_nothing_is_written(tmp_path):
    for flag in ("--plot", "--csv"):
        code, _, err = run_cli(["simulate", "--duration", "0.1", flag, str(tmp_path)])
        assert code == 2 and "is a directory" in err, err
    assert list(tmp_path.iterdir()) == []
    assert not Path(str(tmp_path) + ".png").exists()


def test_an_output_is_renamed_into_place_only_when_complete(tmp_path):
    from nhsmc_ros.outputs import atomic_output

    target = tmp_path / "out.csv"
    target.write_text("old\n")
    with pytest.raises(RuntimeError):
        with atomic_output(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("failed half way")
    assert target.read_text() == "old\n" and sorted(tmp_path.iterdir()) == [target]
    with atomic_output(target) as tmp:
        tmp.write_text("new\n")
    assert target.read_text() == "new\n" and sorted(tmp_path.iterdir()) == [target]


@pytest.mark.parametrize("argv,needle", [
    (["simulate", "--params", ""], "needs a file name"),
    (["simulate", "--csv", ""], "needs a file name"),
    (["analyze", ""], "needs a file name"),
    (["demo", "--duration", "nan"], "positive and finite"),
    (["demo", "--duration", "inf"], "positive and finite"),
    (["recover", str(BAG), "/dev/full", "--overwrite"], "not a regular file"),
    (["recover", str(BAG), "/nonexistent-folder/x.mcap"], "is not a directory"),
])
def test_empty_paths_non_finite_durations_and_device_outputs_are_refused(argv, needle):
    code, _, err = run_cli(argv)
    assert code == 2 and needle in err and len(err.strip().splitlines()) == 1, err
    assert Path("/dev/full").is_char_device() and not Path("/nonexistent-folder").exists()


@pytest.mark.parametrize("module,args", [
    ("plant_node", ["-p", "rate:=-5.0"]),
    ("plant_node", ["-p", "rate:=fast"]),
    ("player", ["-p", f"bag:={BAG}", "-p", "rate:=.nan"]),
    ("smc_node", ["-p", "state_timeout:=abc"]),
])
def test_a_node_given_an_out_of_range_parameter_exits_with_one_line(module, args, ros_env):
    import subprocess

    proc = subprocess.run([sys.executable, "-m", f"nhsmc_ros.nodes.{module}", "--ros-args",
                           *args], capture_output=True, text=True, timeout=60, env=ros_env)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and "[FATAL]" in proc.stderr, proc.stderr
    said = [line for line in (proc.stdout + proc.stderr).splitlines()
            if "[ERROR]" in line or "[FATAL]" in line]
    assert len(said) == 1, said  # the FATAL line alone


@pytest.mark.parametrize("module,needle", [("smc_node", "controller.smc.k ["),
                                           ("plant_node", "lockstep ["),
                                           ("recorder", "own_namespace [")])
def test_a_node_asked_for_help_prints_its_usage_and_starts_nothing(module, needle, ros_env):
    import subprocess

    proc = subprocess.run([sys.executable, "-m", f"nhsmc_ros.nodes.{module}", "--help"],
                          capture_output=True, text=True, timeout=60, env=ros_env)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith(f"usage: ros2 run nhsmc_ros {module}") and needle in proc.stdout
    assert "[INFO]" not in proc.stdout + proc.stderr  # no node was made
