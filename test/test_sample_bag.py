"""The shipped sample recording analyses to the paper's figures."""

import json
import subprocess
import sys
from pathlib import Path

BAG = Path(__file__).resolve().parent.parent / "bags" / "paper_demo.mcap"


def test_sample_bag_is_small_and_meets_the_paper_thresholds(tmp_path):
    assert BAG.stat().st_size <= 5 * 1024 * 1024
    proc = subprocess.run([sys.executable, "-m", "nhsmc_ros.cli", "analyze", str(BAG), "--json",
                           "--plot", str(tmp_path / "f.png")], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    m = json.loads(proc.stdout)
    assert m["duration_s"] > 9.5
    assert m["reaching_time_s"] <= 0.3
    for z in ("y", "theta"):
        assert m["max_abs_e_after_settle"][z] < 0.02 and m["rms_e"][z] < 0.005
    assert m["loop"]["answered_share"] > 0.9


def test_sample_bag_holds_the_configuration_it_was_run_with():
    from nhsmc_ros.analysis import load_run

    run = load_run(str(BAG))
    assert run.configuration_source == "recording (/smc_node)"
    assert run.values["controller.smc.k"] == [10.0, 10.0]
