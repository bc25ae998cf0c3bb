"""The full corruption campaign on the sample recording (with and without a data-section CRC):
damage of every kind, valid files of other writers, messages stored twice, pages swapped, and
files that shrink under the reader; writes the summary table to docs/corruption-campaign.md and
exits 1 on any bad outcome.

    python benchmarks/corruption_campaign.py [--flips 200] [--truncations 67] [--swaps 40]
        [--shrinks 12] [--jobs 2]
"""

from __future__ import annotations

import argparse
import multiprocessing
import random
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "test" / "helpers"))
sys.path.insert(0, str(ROOT))
import corruption as cc  # noqa: E402

BAG = ROOT / "bags" / "paper_demo.mcap"
_JOBS: list[tuple[str, cc.Case]] = []
_REFS: dict[str, cc.Reference] = {}
_FOLDER: list[Path] = []


def _run(i: int) -> tuple[str, cc.Outcome, float]:
    """One case in a forked worker (the cases and references are inherited, not pickled)."""
    variant, case = _JOBS[i]
    where = _FOLDER[0] / f"case-{i}"
    t0 = time.monotonic()
    if case.kind == "shrinking":
        command, delay, size = case.special.split(":")  # type: ignore[union-attr]
        out = cc.shrinking(_REFS[variant].buf * 4, where, command, float(delay), int(size))
    else:
        out = cc.run_case(case, _REFS[variant], where)
    cc.cleanup(where)
    where.rmdir()
    return variant, out, time.monotonic() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--flips", type=int, default=200)
    ap.add_argument("--truncations", type=int, default=67)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--swaps", type=int, default=40)
    ap.add_argument("--shrinks", type=int, default=12)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default=str(ROOT / "docs" / "corruption-campaign.md"))
    args = ap.parse_args()
    base = BAG.read_bytes()
    with tempfile.TemporaryDirectory(prefix="nhsmc_campaign_") as folder:
        _FOLDER.append(Path(folder))
        for n, (variant, buf) in enumerate((("rosbag2 (no data CRC)", base),
                                            ("data CRC", cc.with_data_crc(base)))):
            _REFS[variant] = cc.Reference.of(buf, Path(folder) / f"ref-{n}")
            _JOBS.extend((variant, c) for c in cc.all_cases(
                buf, args.flips, args.truncations, args.seed, zeros_mb=100,
                folder=Path(folder) / f"writers-{n}", n_swaps=args.swaps))
            rng = random.Random(args.seed + n)
            for k in range(args.shrinks):  # the file (4 copies) cut while a reader reads it
                size = rng.choice([0, 100, 4096, rng.randrange(4 * len(buf))])
                _JOBS.append((variant, cc.Case("shrinking", "shrinking", special=(
                    f"{('analyze', 'recover')[k % 2]}:{rng.uniform(0.0, 1.5):.2f}:{size}"))))
        t0 = time.monotonic()
        results = []
        with multiprocessing.get_context("fork").Pool(args.jobs) as pool:
            for n, res in enumerate(pool.imap_unordered(_run, range(len(_JOBS))), 1):
                results.append(res)
                if n % 25 == 0 or n == len(_JOBS):
                    print(f"\r{n}/{len(_JOBS)} cases, {time.monotonic() - t0:.0f} s", end="",
                          file=sys.stderr, flush=True)
        print(file=sys.stderr)
    table = Counter((v, o.kind, o.analyze, o.recover) for v, o, _ in results)
    bad = [(v, o) for v, o, _ in results if not o.ok]
    slowest = max(results, key=lambda r: r[2])
    lines = ["# Corruption campaign", "",
             f"`python benchmarks/corruption_campaign.py --flips {args.flips} --truncations "
             f"{args.truncations} --swaps {args.swaps} --shrinks {args.shrinks} --seed "
             f"{args.seed}` on `bags/paper_demo.mcap`, as shipped "
             "(no data-section CRC, like rosbag2's writer) and with its data-section CRC filled "
             f"in: {len(results)} cases, each bounded at {cc.BOUND_S:g} s per command.", "",
             "analyze: `equal` = the undamaged result, `warned` = exit 0 with the damage "
             "warning and JSON `damage`, `refused` = one line, exit 1/2. recover: `kept` = "
             "every message of every intact chunk (wherever damage moved it) kept, once, and "
             "nothing invented (counted by the `mcap` library).", "",
             "Kinds beside damage: `valid` = the recording as other writers write it (the "
             "`mcap` Writer with lz4, no compression, no chunks, no summary, no statistics, "
             "channels only in chunks, no chunk or no message index, small chunks, shuffled, "
             "two channels per topic; rosbags with zstd per message; ros2idl, protobuf and "
             "schemaless JSON channels and two types on one topic): analyze must be `equal` "
             "with no damage and recover `kept whole` (every message, every channel and schema "
             "as written). `duplicates` = messages stored twice (the file three times in a "
             "row, a chunk after itself; `two files glued` is among the structural cases): "
             "analyze `equal, warned`, recover keeps each once. `swapped pages` = two 4 KiB "
             "pages swapped in the recording rewritten in 1.5 KiB chunks. `shrinking` = "
             "`analyze` or `recover` in a process of its own while the file (the recording "
             "four times) is cut: `answered` (a result) or `refused` (one line), never a "
             "signal.", "",
             "| file | damage | analyze | recover | cases |", "| --- | --- | --- | --- | ---: |"]
    for (v, kind, a, r), n in sorted(table.items()):
        lines.append(f"| {v} | {kind} | {a} | {r} | {n} |")
    lines += ["", f"Bad outcomes (traceback, hang, silent wrong answer, intact data lost, "
              f"invented data): **{len(bad)}**.",
              f"Slowest case: {slowest[2]:.2f} s ({slowest[1].case}).", ""]
    for v, o in bad:
        lines.append(f"- {v}: {o.case}: analyze {o.analyze}, recover {o.recover}: {o.detail}")
    text = "\n".join(lines) + "\n"
    Path(args.out).write_text(text)
    print(text)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
