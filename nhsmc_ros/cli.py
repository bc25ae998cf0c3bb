"""`nhsmc`: simulate offline, run the ROS loop (demo), analyse, replay and recover recordings."""

from __future__ import annotations

import argparse
import contextlib
import csv
import math
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any, NoReturn, Sequence

from .core.batch import run_one
from .core.config import scenario_from_params
from .core.plant import ENGINES
from .core.errors import ConfigError
from .core.laws import names as law_names
from .core.systems import SYSTEMS
from .core.param_files import load_params_file, load_params_files
from .core.qos_overrides import (LOCKSTEP_DEPTH, LOCKSTEP_DRAIN_S, LOCKSTEP_STREAMS,
                                 lockstep_overrides)
from .exit_codes import classify
from .outputs import OutputError, atomic_output, dumps, refuse_inputs, same_file


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the program is, so that it stops as on Ctrl-C: what it was
    writing is finished or removed (no temporary file is left), its children are stopped."""


def _on_sigterm(signum: int, frame: Any) -> None:
    raise Terminated(f"signal {signum}")


class UsageError(ConfigError):
    """A bad argument or input file: reported in one line, exit code 2."""


def _file_name(text: str) -> str:
    """A path argument: never empty (an empty one would silently mean 'not given')."""
    if not text.strip():
        raise argparse.ArgumentTypeError("needs a file name, got an empty string")
    return text


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{self.prog}: {message}")


def _metrics_table(metrics: dict[str, Any], columns: Sequence[tuple[str, dict[str, Any]]] = ()
                   ) -> str:
    runs = [(name, _flat(m)) for name, m in (list(columns) or [("value", metrics)])]
    lines = [f"{'metric':<34}" + "".join(f"{name:>18}" for name, _ in runs)]
    for key, value in runs[0][1].items():
        if key == "unavailable" or (key == "damage" and all(m.get(key) is None
                                                            for _, m in runs)):
            continue
        if isinstance(value, dict):
            for sub in value:
                row = [m.get(key, {}).get(sub) if isinstance(m.get(key), dict) else None
                       for _, m in runs]
                lines.append(f"{key + '[' + sub + ']':<34}" + "".join(_fmt(v) for v in row))
        else:
            lines.append(f"{key:<34}" + "".join(_fmt(m.get(key)) for _, m in runs))
    for name, m in runs:
        for key, why in (m.get("unavailable") or {}).items():
            lines.append(f"{key}{f' ({name})' if len(runs) > 1 else ''}: not computed, {why}")
    return "\n".join(lines)


def _flat(metrics: dict[str, Any]) -> dict[str, Any]:
    """Nested metric groups (slip) as `group.metric` entries."""
    out: dict[str, Any] = {}
    for key, value in metrics.items():
        if key != "loop" and isinstance(value, dict) and any(isinstance(v, dict)
                                                             for v in value.values()):
            out.update({f"{key}.{k}": v for k, v in value.items()})
        else:
            out[key] = value
    return out


def _fmt(v: Any) -> str:
    if v is None:
        return f"{'-':>18}"
    if isinstance(v, float):
        return f"{v:>18.6g}"
    return f"{str(v):>18}"


def _given_params(args: argparse.Namespace) -> dict[str, Any]:
    """The parameters of the --params files (a later file's over an earlier's, as ROS reads
    several --params-file) with --system."""
    params = load_params_files(args.params or ())
    if args.system:
        if params.get("system.type", args.system) != args.system:
            raise UsageError(f"--system {args.system} contradicts system.type "
                             f"{params['system.type']!r} in {', '.join(args.params)}")
        params["system.type"] = args.system
    return params


def cmd_model(args: argparse.Namespace) -> int:
    """The MJCF model the MuJoCo plant generates for these parameters; with --from-urdf or
    --from-topic, the diffdrive parameters of a robot's URDF instead."""
    from .core.mjcf import robot_mjcf

    refuse_inputs([("--out", args.out)], [*(("--params", p) for p in args.params or ()),
                                           ("--from-urdf", args.from_urdf)])
    if args.from_urdf or args.from_topic:
        return _model_from_urdf(args)
    sc = scenario_from_params(_given_params(args))
    return _emit(robot_mjcf(sc.truth, sc.mujoco), args.out)


def _emit(text: str, out: str | None) -> int:
    """`text` to the file `out` (written whole, or not at all), else to stdout."""
    if out:
        with atomic_output(out) as tmp:
            Path(tmp).write_text(text)
    else:
        sys.stdout.write(text)
    return 0


def _model_from_urdf(args: argparse.Namespace) -> int:
    from .core.urdf import from_urdf, urdf_params_text

    if args.from_urdf and args.from_topic:
        raise UsageError("--from-urdf or --from-topic, not both")
    if args.params or args.system:
        raise UsageError("--from-urdf/--from-topic read the system from the robot's URDF: "
                          "no --params or --system")
    if args.from_urdf:
        source, text = args.from_urdf, Path(args.from_urdf).read_text()
    else:
        from .robot_description import read_robot_description

        source, text = f"topic {args.from_topic}", read_robot_description(args.from_topic)
    wheels = _names(args.wheel_joints, "--wheel-joints") or []
    model = from_urdf(text, wheels, args.wheel_radius)
    for note in model.notes:
        print(f"nhsmc model: {note}", file=sys.stderr)
    out = (dumps({**model.system_params(), "wheel_joints": list(model.wheel_joints),
                  "total_mass": model.total_mass, "yaw_inertia_axle": model.yaw_inertia_axle,
                  "lateral_com": model.lateral_com, "notes": list(model.notes)}) + "\n"
           if args.json else urdf_params_text(model, source))
    return _emit(out, args.out)


def cmd_simulate(args: argparse.Namespace) -> int:
    refuse_inputs([("--csv", args.csv), ("--plot", args.plot)],
                  [("--params", p) for p in args.params or ()])
    params = _given_params(args)
    if args.law:
        params["controller.law"] = args.law
    if args.engine:
        params["plant.engine"] = args.engine
    if args.duration is not None:
        params["simulation.duration"] = args.duration
    if args.rate is not None:
        params["simulation.rate"] = args.rate
    sc = scenario_from_params(params)
    outcome = run_one(sc, record=True)
    if outcome.record is None or outcome.metrics is None:
        why = f"the run diverged: {outcome.error}"
        skipped = [o for o in ("--csv", "--plot") if getattr(args, o[2:])]
        print(f"nhsmc simulate: {why}" + (f"; {' and '.join(skipped)} not written (no record)"
                                          if skipped else ""), file=sys.stderr)
        print(dumps({"error": why}) if args.json else why)
        return 0
    record, metrics = outcome.record, outcome.metrics
    if args.csv:
        _write_csv(args.csv, record.columns())
    if args.plot:
        _plot(args.plot, [("simulate", record.plot_series())], sc.model.output_names)
    if args.json:
        print(dumps(metrics))
    else:
        print(_metrics_table(metrics))
    return 0


LOCKSTEP_WALL_PER_S = 60.0
"""Wall s per simulated s after which `demo --lockstep` takes its plant for hung (a step
measured 0.4-0.8 ms here: 1 ms of simulated time)."""


def cmd_demo(args: argparse.Namespace) -> int:
    """The whole closed loop: recorder, plant, SMC and reference as separate processes."""
    import tempfile

    from .launcher import ProcessGroup, ros_environment
    from .loop import LOOP_TOPICS, Loop, LoopError
    from .resources import package_file

    if not 0 < args.duration < math.inf:
        raise UsageError(f"nhsmc demo: --duration must be positive and finite, got "
                         f"{args.duration}")
    params = Path(args.params) if args.params else package_file("config/paper.yaml")
    refuse_inputs([("--out", args.out)], [("--params", params)])
    load_params_file(params)
    out = Path(args.out)
    if out.exists() and not args.overwrite:
        raise UsageError(f"nhsmc demo: {out} exists: refusing to overwrite it (--overwrite)")
    log_dir = Path(args.log_dir or tempfile.mkdtemp(prefix="nhsmc_demo_"))
    env = ros_environment(log_dir=log_dir / "ros")
    say = (lambda *a: print(*a, file=sys.stderr)) if args.json else print
    say(f"nhsmc demo: {args.duration:g} s closed loop, recording to {out}, logs in {log_dir}")
    say(f"nhsmc demo: {_realtime_said(args)}")
    extra: dict[str, dict[str, Any]] = {
        "recorder": {"topics": LOOP_TOPICS, "overwrite": args.overwrite},
        "plant_node": {"lockstep": True, "stop_after": args.duration, "clock_period": 0.02}
        if args.lockstep else {},
        "smc_node": {"reference_wait": True, "reference_timeout": 0.0} if args.lockstep else {},
    }
    if args.lockstep:  # every sample is the result: a held-up recorder must lose none
        for node in LOCKSTEP_STREAMS:
            extra.setdefault(node, {}).update(lockstep_overrides(node))
        extra["recorder"].update(queue_depth=LOCKSTEP_DEPTH, stop_drain=LOCKSTEP_DRAIN_S)
    with ProcessGroup(log_dir, env) as group:
        loop = Loop(group, str(params), lockstep=args.lockstep, output=str(out), extra=extra,
                    realtime=not args.no_realtime)
        try:
            loop.start(tracking=not args.lockstep)  # lockstep: the plant holds until then
        except LoopError as exc:
            group.stop()
            return _demo_failure(group, f"the loop did not start: {exc}")
        t_start = time.monotonic()
        cpu_start = {name: proc.cpu_s() for name, proc in group.procs.items()}
        plant = group.procs["plant_node"]
        # lockstep: the run ends when the plant has simulated it (or says why it could not),
        # however slow the computer; the bound only catches a plant that hangs
        deadline = t_start + (LOCKSTEP_WALL_PER_S * args.duration + 120.0 if args.lockstep
                              else args.duration + 0.2)
        unfinished = args.lockstep
        while time.monotonic() < deadline:
            if args.lockstep and plant.returncode == 0:
                plant.stopped, unfinished = True, False
                break
            if group.crashed():
                break
            time.sleep(0.02)
        wall = time.monotonic() - t_start
        cpu = {name: (used - before) / wall for name, proc in group.procs.items()
               if (used := proc.cpu_s()) is not None
               and (before := cpu_start.get(name)) is not None}
        crashed = group.crashed()
        codes = loop.stop()
    bad = {n: c for n, c in codes.items() if c not in (0, None)} | {p.name: p.returncode
                                                                     for p in crashed}
    if bad:
        return _demo_failure(group, "node(s) failed: " + ", ".join(
            f"{n} (exit {c})" for n, c in sorted(bad.items())))
    if unfinished:
        return _demo_failure(group, f"the lockstep plant did not finish {args.duration:g} s of "
                             f"simulated time within {wall:.0f} s: no result")
    from .analysis import load_run, run_metrics

    from .mcap_io.split import written_files

    run = load_run([str(f) for f in written_files(out)] or str(out), series=False)
    metrics = run_metrics(run)
    metrics["wall_s"] = wall
    metrics["lockstep"] = bool(args.lockstep)
    metrics["cpu_share"] = cpu  # of one core, per node, while the loop ran
    _warn_damage(str(out), run.integrity)
    _warn_interruptions(str(out), run.health)
    if args.json:
        print(dumps(metrics))
    else:
        print(_metrics_table(metrics))
    return 0


def _realtime_said(args: argparse.Namespace) -> str:
    """Which scheduling the demo's plant and SMC get (the nodes log what they got)."""
    from .core.node_params import THREAD_PRIORITY
    from .realtime import HOW_TO_ALLOW, refusal

    if args.lockstep:
        return "plant and SMC at normal priority (lockstep: its time is simulated)"
    if args.no_realtime:
        return "plant and SMC at normal priority (--no-realtime)"
    priority = int(THREAD_PRIORITY.default)
    why = refusal(priority)
    if why is None:
        return (f"plant and SMC at real-time priority (SCHED_FIFO {priority}, unless --params "
                "sets their thread_priority; --no-realtime: normal priority)")
    return (f"real-time priority is not permitted here ({why}): the loop runs at normal "
            f"priority and keeps time only on a quiet computer; {HOW_TO_ALLOW}")


def _write_csv(path: str | Path, cols: dict[str, Any]) -> None:
    with atomic_output(path) as tmp, open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        w.writerows(zip(*(c.tolist() for c in cols.values())))


PLOT_FORMATS = (".png", ".pdf", ".svg")


def _plot(path: str, runs, output_names) -> None:
    from .plotting import plot_figures

    if Path(path).suffix.lower() not in PLOT_FORMATS and not Path(path).is_dir():
        raise UsageError(f"nhsmc: --plot {path}: give a file name ending in "
                         f"{', '.join(PLOT_FORMATS)}")
    with atomic_output(path) as tmp:
        plot_figures(tmp, runs, output_names)


def _warn_damage(label: str, integrity) -> None:
    if not integrity.whole:
        print(f"nhsmc: warning: {label} is damaged; these results use only what is intact: "
              f"{integrity.describe()} (all in the JSON 'damage')", file=sys.stderr)


def _warn_interruptions(label: str, health: dict[str, Any]) -> None:
    from .analysis import INTERRUPTION_PERIODS, degradation

    degraded = degradation(health)
    if degraded:
        print(f"nhsmc: warning: in {label} {degraded}", file=sys.stderr)

    if health.get("interruptions"):
        print(f"nhsmc: warning: in {label} the loop was interrupted {health['interruptions']} "
              f"time(s), longest {health['longest_interruption_s']:.3f} s (no state or no "
              f"torque for more than {INTERRUPTION_PERIODS} periods: a stalled process?); the "
              "tracking figures include its effect", file=sys.stderr)


def _demo_failure(group, reason: str) -> int:
    print(f"nhsmc demo: {reason}", file=sys.stderr)
    for proc in group.procs.values():
        tail = proc.log().strip().splitlines()[-5:]
        if tail:
            print(f"--- {proc.name} ({proc.log_path}):", *tail, sep="\n  ", file=sys.stderr)
    return 1


def cmd_analyze(args: argparse.Namespace) -> int:
    from .analysis import run_metrics
    from .run_outputs import PlotSamples

    from .mcap_io.recording import recording_files

    recordings = [recording_files(args.bag), *([recording_files(args.compare)]
                                               if args.compare else [])]
    inputs = [*(("BAG", f) for files in recordings for f in files),
              ("--params", args.params)]
    refuse_inputs([("--plot", args.plot)], inputs)
    if args.csv:
        refuse_inputs([(f"--csv {args.csv}:", Path(args.csv) / name)
                       for files in recordings for name in _run_csv_names(files[0].name)],
                      inputs)
        _csv_folder(Path(args.csv))
    params = load_params_file(args.params) if args.params else None
    runs = []
    with contextlib.ExitStack() as stack:
        for files in recordings:
            plot = PlotSamples() if args.plot else None
            sinks = [*([plot] if plot else []),
                     *([_csv_sink(stack, Path(args.csv), files[0].name)] if args.csv else [])]
            run = _load([str(f) for f in files], params, args.namespace, sinks)
            runs.append((files[0].name, run, plot))
    results = [(label, run_metrics(run)) for label, run, _ in runs]
    for (_, run, _), path in zip(runs, (" ".join(args.bag), args.compare)):
        if args.strict and not run.integrity.whole:
            from .mcap_io.errors import BagError

            raise BagError(f"{path} is damaged (--strict): {run.integrity.describe()}")
        _warn_damage(str(path), run.integrity)
        _warn_interruptions(str(path), run.health)
    if args.plot:
        _plot(args.plot, [(plot.label(label), plot.series()) for label, _, plot in runs
                          if plot is not None], runs[0][1].system.output_names)
    if args.json:
        out = results[0][1] if len(results) == 1 else {label: m for label, m in results}
        print(dumps(out))
    else:
        flat = [(label, {**{k: v for k, v in m.items() if k not in ("loop", "damage")},
                         **m["loop"]}) for label, m in results]
        print(_metrics_table(flat[0][1], flat))
    return 0


def _load(path: Sequence[str], params: Any, namespace: str | None, sinks: Sequence[Any]
          ) -> Any:
    from .analysis import load_run

    return load_run(path, params, namespace=namespace, series=False, sinks=sinks)


def _csv_folder(folder: Path) -> None:
    if folder.exists() and not folder.is_dir():
        raise OutputError(f"cannot write CSV files into {folder}: not a directory", True)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create {folder}: {exc.strerror}") from None


def _csv_sink(stack: contextlib.ExitStack, folder: Path, bag: str) -> Any:
    """The run's two CSV files, written as it is read (each renamed into place at the end)."""
    from .run_outputs import CsvSink

    files = [stack.enter_context(open(stack.enter_context(atomic_output(folder / name)), "w",
                                      newline=""))
             for name in _run_csv_names(Path(bag).name)]
    return CsvSink(*files)


def _run_csv_names(bag: str) -> tuple[str, str]:
    stem = Path(bag).stem
    return f"{stem}_tracking.csv", f"{stem}_torques.csv"


def cmd_replay(args: argparse.Namespace) -> int:
    from .mcap_io.recording import open_recording, recording_files

    recording = open_recording(recording_files(args.bag))
    topics = recording.topics
    recording.close()
    unknown = sorted(set(args.topics or []) - set(topics))
    if unknown:
        raise UsageError(f"nhsmc replay: {args.bag} has no topic(s) {unknown}; it has "
                         f"{sorted(topics)}")
    ros = ["--ros-args", "-p", f"bag:={args.bag}", "-p", f"rate:={args.rate}",
           "-p", f"start:={args.start}", "-p", f"loop:={str(args.loop).lower()}",
           "-p", f"clock:={str(args.clock).lower()}"]
    if args.topics:
        ros += ["-p", "topics:=[" + ",".join(f"'{t}'" for t in args.topics) + "]"]
    for rule in args.remap or []:
        if ":=" not in rule:
            raise UsageError(f"nhsmc replay: --remap needs from:=to, got {rule!r}")
        ros += ["-r", rule]
    from .nodes.player import main as player_main

    return player_main(["nhsmc_replay", *ros])


def cmd_info(args: argparse.Namespace) -> int:
    from .info import as_dict, text
    from .mcap_io.errors import BagError
    from .mcap_io.info import bag_info
    from .progress import Progress

    from .mcap_io.recording import recording_files

    found, failed = [], 0
    for path in [f for given in args.bags for f in (
            recording_files(given) if Path(given).is_dir() else [given])]:
        progress = Progress(f"verifying {path}") if args.verify else None
        try:
            found.append(bag_info(path, args.verify, progress))
        except BagError as exc:
            print(f"nhsmc: {exc}", file=sys.stderr)
            failed += 1
        finally:
            if progress is not None:
                progress.close()
    if args.json:
        print(dumps({"files": [as_dict(info) for info in found]}))
    else:
        print("\n\n".join(text(info) for info in found))
    return 1 if failed else 0


def cmd_recover(args: argparse.Namespace) -> int:
    from .mcap_io.errors import BagError
    from .mcap_io.recover import recover

    src, dst = Path(args.src), Path(args.dst)
    if same_file(src, dst):
        raise UsageError(f"nhsmc recover: OUT {dst} is IN {src}: recover writes a new file")
    if dst.exists() and not dst.is_file():
        raise UsageError(f"nhsmc recover: OUT {dst} is not a regular file")
    if not dst.parent.is_dir():
        raise UsageError(f"nhsmc recover: {dst.parent} (OUT's folder) is not a directory")
    if dst.exists() and not args.overwrite:
        raise UsageError(f"nhsmc recover: {dst} exists: refusing to overwrite it (--overwrite)")
    from .progress import Progress

    progress = Progress(f"recovering {src}")
    with atomic_output(dst) as tmp:
        try:
            salvage = recover(src, tmp, file_name=dst.name, progress=progress)
        finally:
            progress.close()
        if not salvage.messages:
            raise BagError(f"{src}: no intact message to recover "
                           f"({'; '.join(salvage.integrity.problems[:2]) or 'no messages'})")
    report = salvage.as_dict()
    if args.json:
        print(dumps(report))
        return 0
    say = print
    say(f"recovered {salvage.messages} messages on {len(salvage.kept)} topics into {dst}")
    t0 = min(k.first_ns for k in salvage.kept.values() if k.first_ns is not None)

    def span(a: int | None, b: int | None) -> str:
        return "" if a is None or b is None else \
            f", log time {(a - t0) * 1e-9:.3f}-{(b - t0) * 1e-9:.3f} s"
    for topic, k in sorted(salvage.kept.items()):
        say(f"  kept {topic}: {k.messages} messages{span(k.first_ns, k.last_ns)}")
    damage = salvage.integrity
    for topic, loss in sorted(damage.lost.items()):
        n = "an unknown number of" if loss.messages is None else loss.messages
        say(f"  dropped {topic}: {n} messages{span(loss.first_ns, loss.last_ns)}")
    for problem in damage.problems + ([f"... and {damage.more} more"] if damage.more else []):
        say(f"  damage: {problem}")
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    """Every law of the suite on every scenario, offline: one table (or JSON object)."""
    from . import suite
    from .sweep.runner import default_workers

    if args.duration is not None and not 0 < args.duration < math.inf:
        raise UsageError(f"nhsmc compare: --duration must be positive, got {args.duration}")
    if args.jobs is not None and args.jobs < 1:
        raise UsageError(f"nhsmc compare: --jobs must be at least 1, got {args.jobs}")
    args.jobs = args.jobs or default_workers()
    refuse_inputs([("--markdown", args.markdown), ("--plot", args.plot)],
                  [("--laws-file", args.laws_file), ("--scenarios-dir", args.scenarios_dir)]
                  + [("a scenario file", f) for f in suite.scenario_files(args.scenarios_dir)])
    laws = suite.load_laws(args.laws_file)
    chosen = suite.select(laws.laws, _names(args.laws, "--laws"), "law(s)")
    scenarios = suite.select(suite.load_scenarios(args.scenarios_dir),
                             _names(args.scenarios, "--scenarios"), "scenario(s)")
    t0 = time.monotonic()

    def progress(done: int, total: int, cell) -> None:
        if not args.quiet:
            print(f"nhsmc compare: [{done}/{total}] {cell.scenario} / {cell.law} "
                  f"({time.monotonic() - t0:.1f} s)", file=sys.stderr, flush=True)

    cells = suite.run_suite(chosen, scenarios, args.duration, progress, args.jobs)
    if args.plot:
        from .plotting import comparison_grid

        comparison_grid(Path(args.plot), cells)
    if args.markdown:
        with atomic_output(args.markdown) as tmp:
            Path(tmp).write_text(suite.markdown_table(cells) + "\n")
    result = suite.result_object(cells, laws, scenarios)
    if args.json:
        print(dumps(result))
        return 0
    print(suite.text_table(cells))
    goal = result["goal"]
    if goal["scenarios"]:
        print("\n" + suite.goal_summary(goal) + "".join(
            f"\n  missed in {n}: " + _goal_text(g) for n, g in goal["scenarios"].items()
            if not g["met"]))
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    """A sweep file's runs on Dask (or in this process), their rows, summary and figures."""
    from . import sweep as sw

    if args.workers is not None and args.scheduler:
        raise UsageError("nhsmc sweep: --workers starts a local cluster; with --scheduler the "
                         "cluster's workers run it")
    if args.workers is not None and args.workers < 0:
        raise UsageError(f"nhsmc sweep: --workers must be >= 0, got {args.workers}")
    if args.scheduler and not args.scheduler.startswith(("tcp://", "tls://", "inproc://")):
        raise UsageError(f"nhsmc sweep: --scheduler is an address tcp://HOST:PORT, got "
                         f"{args.scheduler!r}")
    spec = sw.load_sweep(args.sweep)
    out = Path(args.out or f"{Path(args.sweep).stem}_sweep")
    workers = sw.runner.default_workers() if args.workers is None else args.workers
    t0 = time.monotonic()
    try:
        result = sw.run_sweep(spec, out, workers, args.scheduler, args.plot, args.overwrite,
                              None if args.quiet else sys.stderr)
    except sw.SweepError as exc:
        print(f"nhsmc sweep: {exc} (the finished runs are kept in {out}; rerun to resume)",
              file=sys.stderr)
        return 1
    elapsed = time.monotonic() - t0
    for warning in result.warnings:
        print(f"nhsmc sweep: warning: {warning}", file=sys.stderr)
    if args.json:
        print(dumps(result.summary))
    else:
        print(sw.table.summary_text(result.summary, spec))
        ran = result.summary["finished"] - result.resumed
        where = f" {result.execution.where}" if result.execution else ""
        print(f"{ran} runs in {elapsed:.1f} s{where}"
              + (f" ({result.resumed} were done in {out})" if result.resumed else "")
              + "; wrote " + ", ".join(str(f) for f in result.files))
    if result.interrupted:
        print(f"nhsmc sweep: interrupted: {result.summary['finished']} of "
              f"{result.summary['runs']} runs kept in {out}; the same command resumes",
              file=sys.stderr)
        raise result.interrupted
    return 0


def _names(text: str | None, option: str) -> list[str] | None:
    if text is None:
        return None
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise UsageError(f"{option} needs names separated by commas, got "
                         f"{text!r}")
    return names


def _goal_text(g: dict[str, Any]) -> str:
    worst = {k: max((v for v in g[k].values() if v is not None), default=None)
             for k in ("max_abs_e", "rms_e")}
    return ", ".join(f"{k} x{v:.3g}" if v is not None else f"{k} -" for k, v in worst.items()) \
        + (f", TV {g['tv_share']:.1%}" if g["tv_share"] is not None else ", TV -")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="nhsmc", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    sim = sub.add_parser("simulate", help="offline closed loop without ROS")
    sim.add_argument("--system", choices=tuple(SYSTEMS))
    sim.add_argument("--law", choices=law_names(), help="controller.law (docs/control.md)")
    sim.add_argument("--engine", choices=ENGINES, help="plant.engine: the exact model or MuJoCo "
                     "physics (needs the mujoco package)")
    sim.add_argument("--duration", type=float, metavar="S")
    sim.add_argument("--rate", type=float, metavar="HZ")
    sim.add_argument("--params", type=_file_name, metavar="FILE.yaml", action="append",
                     help="parameter file; again for more, each over the one before "
                     "(config/diffdrive_figure8.yaml --params config/super_twisting.yaml)")
    sim.add_argument("--json", action="store_true", help="print one JSON object of metrics")
    sim.add_argument("--plot", type=_file_name, metavar="FILE.png",
                     help="draw the paper's Figures 1-6")
    sim.add_argument("--csv", type=_file_name, metavar="FILE.csv", help="write the time series")
    sim.set_defaults(func=cmd_simulate)

    mod = sub.add_parser("model", help="the MuJoCo model (MJCF) the plant generates from the "
                         "system's parameters: a start for plant.model_file; or, from a "
                         "robot's URDF, its diffdrive parameters")
    mod.add_argument("--system", choices=tuple(SYSTEMS))
    mod.add_argument("--params", type=_file_name, metavar="FILE.yaml", action="append",
                     help="parameter file; again for more, each over the one before")
    mod.add_argument("--out", type=_file_name, metavar="FILE")
    mod.add_argument("--from-urdf", type=_file_name, metavar="FILE.urdf",
                     help="print the system.* and wheel_joints parameters of this URDF's "
                          "differential drive (conventions: docs/robots.md)")
    mod.add_argument("--from-topic", metavar="TOPIC",
                     help="as --from-urdf, from a latched std_msgs/String topic such as "
                          "robot_state_publisher's robot_description")
    mod.add_argument("--wheel-joints", metavar="RIGHT,LEFT",
                     help="the drive wheels' joints (default: the two continuous joints)")
    mod.add_argument("--wheel-radius", type=float, metavar="M",
                     help="the wheel radius, for wheels drawn as meshes")
    mod.add_argument("--json", action="store_true", help="the parameters and checks as JSON")
    mod.set_defaults(func=cmd_model)

    demo = sub.add_parser("demo", help="the closed loop over ROS 2 (separate processes), recorded")
    demo.add_argument("--duration", type=float, default=10.0, metavar="S")
    demo.add_argument("--out", default="demo.mcap", type=_file_name, metavar="FILE.mcap")
    demo.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    demo.add_argument("--params", type=_file_name, metavar="FILE.yaml",
                      help="ROS parameter file of the nodes")
    demo.add_argument("--log-dir", type=_file_name, metavar="DIR")
    demo.add_argument("--lockstep", action="store_true",
                      help="the plant owns time (/clock, use_sim_time): deterministic, and as "
                           "fast as the loop can go")
    demo.add_argument("--json", action="store_true")
    demo.add_argument("--no-realtime", action="store_true",
                      help="plant and SMC at normal priority (default: SCHED_FIFO "
                      "thread_priority when permitted)")
    demo.set_defaults(func=cmd_demo)

    ana = sub.add_parser("analyze", help="metrics, loop health and figures of a recording")
    ana.add_argument("bag", type=_file_name, nargs="+", metavar="BAG.mcap",
                     help="a recording: a file, or the files or folder of a split one (read as "
                     "one, in the order of their first message)")
    ana.add_argument("--params", type=_file_name, metavar="FILE.yaml",
                     help="parameters of the run (Lambda, system); default: the configuration "
                     "the recording holds, else the package's paper config")
    ana.add_argument("--json", action="store_true")
    ana.add_argument("--plot", type=_file_name, metavar="FILE.png")
    ana.add_argument("--csv", type=_file_name, metavar="DIR")
    ana.add_argument("--compare", type=_file_name, metavar="OTHER.mcap",
                     help="another recording (a file or a split one's folder)")
    ana.add_argument("--strict", action="store_true",
                     help="refuse a damaged file (exit 1) instead of analysing what is intact")
    ana.add_argument("--namespace", metavar="NS",
                     help="the loop to analyse in a recording of several (/robot1: "
                     "/robot1/state, ...); default: the recorded controller's, else the only "
                     "one")
    ana.set_defaults(func=cmd_analyze)

    cmp = sub.add_parser("compare", help="every law on every scenario of the suite, offline "
                         "(docs/control.md)")
    cmp.add_argument("--laws", metavar="A,B", help="laws of the laws file (default: all)")
    cmp.add_argument("--scenarios", metavar="A,B", help="scenarios (default: all)")
    cmp.add_argument("--duration", type=float, metavar="S", help="instead of each scenario's")
    cmp.add_argument("--json", action="store_true",
                     help="one JSON object: the table, the goal and the recommended parameters")
    cmp.add_argument("--plot", type=_file_name, metavar="DIR",
                     help="write a grid of error and torque plots into DIR")
    cmp.add_argument("--markdown", type=_file_name, metavar="FILE.md",
                     help="write the table as Markdown")
    cmp.add_argument("--laws-file", type=_file_name, metavar="LAWS.yaml",
                     help="default: the package's config/suite/laws.yaml")
    cmp.add_argument("--scenarios-dir", type=_file_name, metavar="DIR",
                     help="default: the package's config/suite/scenarios/")
    cmp.add_argument("--jobs", type=int, metavar="N",
                     help="processes to run the cells on (default: one per usable core)")
    cmp.add_argument("--quiet", action="store_true", help="no progress lines")
    cmp.set_defaults(func=cmd_compare)

    swp = sub.add_parser("sweep", help="a grid or Monte Carlo study of many offline runs on "
                         "Dask (docs/sweeps.md)")
    swp.add_argument("sweep", type=_file_name, metavar="SWEEP.yaml")
    swp.add_argument("--out", type=_file_name, metavar="DIR",
                     help="output folder (default: <sweep file name>_sweep); a rerun into "
                     "the same folder resumes")
    swp.add_argument("--workers", type=int, metavar="N", help="worker processes of the local "
                     "cluster (default: one per core; 0: no Dask, in this process)")
    swp.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                     help="run on this existing Dask cluster instead")
    swp.add_argument("--plot", action="store_true", help="heatmaps (grid) and histograms "
                     "(Monte Carlo) of the metrics into DIR")
    swp.add_argument("--overwrite", action="store_true",
                     help="start again: remove the files an earlier sweep wrote in DIR "
                     "(nothing else in it is touched)")
    swp.add_argument("--json", action="store_true", help="print the summary as JSON")
    swp.add_argument("--quiet", action="store_true", help="no progress bar")
    swp.set_defaults(func=cmd_sweep)

    rep = sub.add_parser("replay", help="republish a recording with its original timing")
    rep.add_argument("bag", type=_file_name, metavar="BAG.mcap",
                     help="a recording: a file, or a split one's folder")
    rep.add_argument("--rate", type=float, default=1.0, metavar="X")
    rep.add_argument("--start", type=float, default=0.0, metavar="S")
    rep.add_argument("--loop", action="store_true")
    rep.add_argument("--clock", action="store_true", help="publish /clock from the log times")
    rep.add_argument("--topics", nargs="+", metavar="TOPIC")
    rep.add_argument("--remap", action="append", metavar="FROM:=TO")
    rep.set_defaults(func=cmd_replay)

    inf = sub.add_parser("info", help="what recordings hold: duration, topics, counts, rates, "
                         "compression, the recorded configuration and whether each is whole")
    inf.add_argument("bags", type=_file_name, nargs="+", metavar="BAG.mcap")
    inf.add_argument("--verify", action="store_true",
                     help="read the data and check it against the summary (default: the "
                     "summary alone, fast at any length)")
    inf.add_argument("--json", action="store_true", help='one JSON object: {"files": [...]}')
    inf.set_defaults(func=cmd_info)

    rec = sub.add_parser("recover", help="salvage every intact message of a damaged, truncated "
                         "or crashed MCAP file into a new one")
    rec.add_argument("src", type=_file_name, metavar="IN.mcap")
    rec.add_argument("dst", type=_file_name, metavar="OUT.mcap")
    rec.add_argument("--overwrite", action="store_true", help="replace an existing OUT")
    rec.add_argument("--json", action="store_true", help="print what was kept and dropped")
    rec.set_defaults(func=cmd_recover)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """The command line; Ctrl-C exits 130 and SIGTERM 143, each after the command cleaned up."""
    parser = build_parser()
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _on_sigterm) if main_thread else None
    try:
        args = parser.parse_args(argv)
        return int(args.func(args) or 0)
    except Terminated:
        return 128 + signal.SIGTERM
    except KeyboardInterrupt:
        return 130
    except Exception as exc:  # noqa: BLE001 - classified: a bug keeps its traceback
        known = classify(exc)
        if known is None:
            raise
        code, message = known
        print(message if isinstance(exc, UsageError) else f"nhsmc: {message}", file=sys.stderr)
        return code
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
