"""`nhsmc`: simulate offline, run the ROS loop (demo), analyse, replay and recover recordings."""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path
from typing import Any, Sequence

from .core.config import load_params_file, scenario_from_params


class UsageError(Exception):
    """A bad argument or input file: reported in one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        raise UsageError(f"{self.prog}: {message}")


def _metrics_table(metrics: dict[str, Any], columns: Sequence[tuple[str, dict[str, Any]]] = ()
                   ) -> str:
    runs = list(columns) or [("value", metrics)]
    lines = [f"{'metric':<34}" + "".join(f"{name:>18}" for name, _ in runs)]
    for key, value in runs[0][1].items():
        if isinstance(value, dict):
            for sub in value:
                row = [m.get(key, {}).get(sub) if isinstance(m.get(key), dict) else None
                       for _, m in runs]
                lines.append(f"{key + '[' + sub + ']':<34}" + "".join(_fmt(v) for v in row))
        else:
            lines.append(f"{key:<34}" + "".join(_fmt(m.get(key)) for _, m in runs))
    return "\n".join(lines)


def _fmt(v: Any) -> str:
    if v is None:
        return f"{'-':>18}"
    if isinstance(v, float):
        return f"{v:>18.6g}"
    return f"{str(v):>18}"


def cmd_simulate(args: argparse.Namespace) -> int:
    from .core.controller import SlidingModeController
    from .core.metrics import result_metrics
    from .core.plant import Plant
    from .core.simulation import simulate

    params: dict[str, Any] = load_params_file(args.params) if args.params else {}
    if args.system:
        if params.get("system.type", args.system) != args.system:
            raise UsageError(f"--system {args.system} contradicts system.type "
                             f"{params['system.type']!r} in {args.params}")
        params["system.type"] = args.system
    if args.duration is not None:
        params["simulation.duration"] = args.duration
    if args.rate is not None:
        params["simulation.rate"] = args.rate
    sc = scenario_from_params(params)
    controller = SlidingModeController(sc.model, sc.gains)
    plant = Plant(sc.truth, sc.disturbance, sc.plant_method, sc.substeps)
    plant.reset(sc.q0, sc.qd0)
    result = simulate(controller, plant, sc.reference, sc.duration, sc.rate)
    metrics = result_metrics(result, sc.threshold, sc.settle_s, sc.model.output_names,
                             sc.model.actuator_names)
    metrics["system"] = sc.model.name
    if args.csv:
        cols = result.as_columns()
        with open(args.csv, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(cols)
            w.writerows(zip(*(c.tolist() for c in cols.values())))
    if args.plot:
        from .plotting import plot_figures

        plot_figures(args.plot, [("simulate", {"t": result.t, "e": result.e,
                                               "e_dot": result.e_dot, "s": result.s})],
                     sc.model.output_names)
    if args.json:
        print(json.dumps(metrics))
    else:
        print(_metrics_table(metrics))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="nhsmc", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    sim = sub.add_parser("simulate", help="offline closed loop without ROS")
    sim.add_argument("--system", choices=("wmr", "diffdrive"))
    sim.add_argument("--duration", type=float, metavar="S")
    sim.add_argument("--rate", type=float, metavar="HZ")
    sim.add_argument("--params", metavar="FILE.yaml")
    sim.add_argument("--json", action="store_true", help="print one JSON object of metrics")
    sim.add_argument("--plot", metavar="FILE.png", help="draw the paper's Figures 1-6")
    sim.add_argument("--csv", metavar="FILE.csv", help="write the time series")
    sim.set_defaults(func=cmd_simulate)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        return int(args.func(args) or 0)
    except UsageError as exc:
        print(str(exc), file=sys.stderr)
        return 2
    except ValueError as exc:
        print(f"nhsmc: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"nhsmc: {exc.filename or ''}: {exc.strerror}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
