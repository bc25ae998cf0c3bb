"""The full scenario suite: every law of config/suite/laws.yaml on every scenario of
config/suite/scenarios/ (each condition on each robot and output) at full length, offline, on
every usable core. Prints the table and the goal; rewrites the goal in docs/control.md, the
whole table in docs/compare/table.md and the plots (docs/compare/errors.png, torques.png).

    python benchmarks/compare_laws.py            # about 6 minutes on two cores
    python benchmarks/compare_laws.py --no-write # print only
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from generated import rewrite
from nhsmc_ros import suite
from nhsmc_ros.plotting import comparison_grid
from nhsmc_ros.sweep.runner import default_workers

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "control.md"
TABLE = ROOT / "docs" / "compare" / "table.md"
BEGIN, END = "<!-- suite:begin (benchmarks/compare_laws.py) -->", "<!-- suite:end -->"


def goal_lines(result: dict) -> list[str]:
    goal = result["goal"]
    lines = [f"| scenario | max\\|e\\| / {goal['baseline']} | rms e / {goal['baseline']} | "
             f"TV / {goal['baseline']} | goal met |", "|---|---|---|---|---|"]
    for name, g in goal["scenarios"].items():
        ratios = [" / ".join(f"{v:.3g}" for v in g[k].values()) for k in ("max_abs_e", "rms_e")]
        lines.append(f"| {name} | {ratios[0]} | {ratios[1]} | {g['tv_share']:.1%} | "
                     f"{'yes' if g['met'] else '**no**'} |")
    summary = suite.goal_summary(goal)
    return [*lines, "", summary[0].upper() + summary[1:] + "."]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--no-write", action="store_true", help="print only")
    args = parser.parse_args()
    laws, scenarios = suite.load_laws(), list(suite.load_scenarios().values())
    t0 = time.perf_counter()
    cells = suite.run_suite(list(laws.laws.values()), scenarios, progress=lambda done, total, c:
                            print(f"[{done}/{total}] {c.scenario} / {c.law}", file=sys.stderr),
                            jobs=default_workers())
    wall = time.perf_counter() - t0
    result = suite.result_object(cells, laws, scenarios)
    print(suite.text_table(cells))
    print("\n".join(goal_lines(result)))
    print(f"\n{len(cells)} runs in {wall:.1f} s on {default_workers()} processes")
    if args.no_write:
        return 0
    comparison_grid(ROOT / "docs" / "compare", cells)
    TABLE.write_text("# `nhsmc compare`: every law on every scenario\n\nWritten by "
                     "benchmarks/compare_laws.py; the figures are explained in "
                     "[control.md](../control.md#the-suite).\n\n"
                     + suite.markdown_table(cells) + "\n")
    rewrite(DOC, BEGIN, END, goal_lines(result))
    print(f"wrote {DOC.relative_to(ROOT)}, {TABLE.relative_to(ROOT)} and docs/compare/*.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
