"""The corruption campaign: a recording damaged in seeded ways (truncations, bit and byte flips
in every region, structural lies with consistent CRCs, special files), each case run through
`nhsmc analyze --json` and `nhsmc recover` in-process with a time bound, and judged:

- analyze: exit 0 with the undamaged result, exit 0 with the damage warning (JSON `damage`), or
  a one-line refusal; never a traceback, a hang, or a different result without the warning;
- recover: every message of every chunk the damage left intact (where it lies now) is kept,
  once, nothing else is invented (all counted by the independent `mcap` library), or a
  one-line refusal.

Beside damage: valid files of other writers (`valid`: analyze gives the original's result with
no damage, recover keeps every message and every channel and schema as written), files that
hold messages twice (`duplicates`: analyze gives the original's result and says so, recover
keeps each message once), and 4 KiB pages swapped in a file of small chunks (`swapped pages`).

Used by test/test_corruption.py (reduced) and benchmarks/corruption_campaign.py (full).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import random
import shutil
import signal
import struct
import subprocess
import sys
import time
import zlib
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator

MAGIC = b"\x89MCAP0\r\n"
BOUND_S = 20.0


@dataclass
class Case:
    name: str
    kind: str
    content: bytes | Callable[[], bytes] | None = None
    """The damaged file, or a function making it (so a campaign holds one copy at a time)."""
    special: str | None = None
    own_reference: bool = False
    """The case is a whole file of its own (rewritten): judge it against itself."""
    original: bytes | None = None
    """The undamaged file the case was made from, when it is not the campaign's."""

    @property
    def data(self) -> bytes | None:
        return self.content() if callable(self.content) else self.content


@dataclass
class Outcome:
    case: str
    kind: str
    analyze: str
    recover: str
    detail: str = ""
    ok: bool = True


def walk_records(buf: bytes, start: int, stop: int) -> Iterator[tuple[int, int, int]]:
    """(offset, opcode, end) of the records of an undamaged region (the generator's own map)."""
    pos = start
    while pos < stop:
        op, length = struct.unpack_from("<BQ", buf, pos)
        yield pos, op, pos + 9 + length
        pos += 9 + length


@dataclass
class Layout:
    """The regions of an undamaged file, found independently of the package's reader."""

    buf: bytes
    records: list[tuple[int, int, int]] = field(default_factory=list)
    summary_start: int = 0
    footer: int = 0

    @classmethod
    def of(cls, buf: bytes) -> "Layout":
        out = cls(buf)
        out.footer = len(buf) - 8 - 29
        out.summary_start = struct.unpack_from("<Q", buf, out.footer + 9)[0]
        out.records = list(walk_records(buf, 8, out.footer + 29))
        return out

    def of_op(self, op: int, summary: bool | None = None) -> list[tuple[int, int, int]]:
        return [r for r in self.records if r[1] == op and (
            summary is None or (r[0] >= self.summary_start) == summary)]

    def regions(self) -> list[tuple[str, int, int]]:
        names = {0x01: "header", 0x03: "schema", 0x04: "channel", 0x06: "chunk",
                 0x07: "message_index", 0x08: "chunk_index", 0x0B: "statistics",
                 0x0C: "metadata", 0x0D: "metadata_index", 0x0E: "summary_offset",
                 0x0F: "data_end", 0x02: "footer"}
        out = [("magic", 0, 8)]
        for pos, op, end in self.records:
            where = "summary." if pos >= self.summary_start and op != 0x02 else ""
            name = where + names.get(op, f"op{op:02x}")
            if op == 0x06:
                clen = struct.unpack_from("<I", self.buf, pos + 9 + 28)[0]
                data = pos + 9 + 32 + clen + 8
                out += [("chunk.header", pos, data), ("chunk.data", data, end)]
            else:
                out.append((name, pos, end))
        out.append(("magic_end", len(self.buf) - 8, len(self.buf)))
        return out


def fix_crcs(buf: bytearray) -> bytearray:
    """Recompute the data-section and summary CRCs (a lie the CRCs cannot see)."""
    lay = Layout.of(bytes(buf))
    data_end = [r for r in lay.records if r[1] == 0x0F]
    if data_end:
        pos = data_end[0][0]
        if struct.unpack_from("<I", buf, pos + 9)[0]:
            struct.pack_into("<I", buf, pos + 9, zlib.crc32(bytes(buf[:pos])))
    struct.pack_into("<I", buf, lay.footer + 25,
                     zlib.crc32(bytes(buf[lay.summary_start:lay.footer + 25])))
    return buf


def with_data_crc(buf: bytes) -> bytes:
    """The file with its data-section CRC filled in (rosbag2's writer leaves it 0)."""
    out = bytearray(buf)
    lay = Layout.of(buf)
    pos = lay.of_op(0x0F)[0][0]
    struct.pack_into("<I", out, pos + 9, zlib.crc32(buf[:pos]))
    return bytes(out)


def _patch(buf: bytes, pos: int, new: bytes) -> bytearray:
    out = bytearray(buf)
    out[pos:pos + len(new)] = new
    return out


def structural(buf: bytes, zeros_mb: int = 8) -> list[Case]:
    """Damage with consistent CRCs, lying lengths, labels and sizes, and special content."""
    lay = Layout.of(buf)
    chunks = lay.of_op(0x06)
    mid = chunks[len(chunks) // 2]
    cases = []

    def add(name: str, data: bytes | bytearray, crcs: bool = True) -> None:
        cases.append(Case(name, "structural", bytes(fix_crcs(bytearray(data)) if crcs else data)))

    indexes = lay.of_op(0x08, summary=True)
    pos, _, end = indexes[len(indexes) // 2]
    add("summary lists all chunks but one", _patch(buf, pos, b"\x80"))
    other = struct.pack("<Q", chunks[0][0])
    add("a chunk index points at another chunk", _patch(buf, pos + 9 + 16, other))
    add("a chunk index states other times", _patch(buf, pos + 9, struct.pack("<Q", 1)))
    add("huge chunk length field", _patch(buf, mid[0] + 1, struct.pack("<Q", 1 << 40)), False)
    add("chunk length field off by 7", _patch(buf, mid[0] + 1, struct.pack(
        "<Q", mid[2] - mid[0] - 9 + 7)), False)
    add("unknown compression label", _patch(buf, mid[0] + 9 + 32, b"zstx"))
    add("chunk labelled lz4", _patch(buf, mid[0] + 9 + 32, b"lz4\x00"))
    add("chunk claims 1 TiB uncompressed", _patch(buf, mid[0] + 9 + 16, struct.pack(
        "<Q", 1 << 40)))
    data = mid[0] + 9 + 32 + 4 + 8 + 4
    add("zstd frame claims 4 GiB", _patch(buf, data + 2, b"\xff\xff\xff\xff"))
    add("chunk CRC wrong", _patch(buf, mid[0] + 9 + 24, b"\x00\x00\x00\x01"))
    schema = lay.of_op(0x03, summary=False)[0]
    cases.append(Case("schema name not UTF-8", "structural",
                      bytes(_patch(buf, schema[0] + 9 + 2 + 4 + 3, b"\xff"))))
    both = bytearray(buf)
    for pos, _, _ in lay.of_op(0x04):
        both[pos + 9 + 2:pos + 9 + 4] = struct.pack("<H", 99)
        break
    first_channel = struct.unpack_from("<H", buf, lay.of_op(0x04)[0][0] + 9)[0]
    for pos, _, _ in lay.of_op(0x04):
        if struct.unpack_from("<H", buf, pos + 9)[0] == first_channel:
            both[pos + 9 + 2:pos + 9 + 4] = struct.pack("<H", 99)
    add("a channel points at a missing schema", both)
    nopkg = bytearray(buf)
    for pos, _, end in lay.of_op(0x03):
        name_len = struct.unpack_from("<I", buf, pos + 9 + 2)[0]
        name = buf[pos + 9 + 6:pos + 9 + 6 + name_len].replace(b"/", b"_")
        nopkg[pos + 9 + 6:pos + 9 + 6 + name_len] = name
    add("schema names lack a package", nopkg)
    dup = bytearray(buf)
    a, b = chunks[1], chunks[2]
    if a[2] - a[0] == b[2] - b[0]:
        dup[b[0]:b[2]] = buf[a[0]:a[2]]
        add("a chunk duplicated over the next", dup)
    add("data-section CRC wrong", _patch(buf, lay.of_op(0x0F)[0][0] + 9, b"\x01\x02\x03\x04"),
        False)
    add("footer summary offset past the end", _patch(buf, lay.footer + 9, struct.pack(
        "<Q", 1 << 50)), False)
    add("statistics count one message more", _patch(
        buf, lay.of_op(0x0B)[0][0] + 9, struct.pack("<Q", struct.unpack_from(
            "<Q", buf, lay.of_op(0x0B)[0][0] + 9)[0] + 1)))
    add(f"magic then {zeros_mb} MB of zeros", MAGIC + bytes(zeros_mb << 20), False)
    add("magic then 4 MB of noise", MAGIC + random.Random(7).randbytes(4 << 20), False)
    add("only the magic", MAGIC, False)
    add("magic at both ends, nothing between", MAGIC + MAGIC, False)
    add("empty file", b"", False)
    add("two files glued", buf + buf, False)
    return cases


def garbage_payloads(buf: bytes, n: int = 98, seed: int = 3) -> Case:
    """A whole, CRC-valid file whose /state payloads are garbage in `n` messages."""
    from mcap.reader import make_reader

    from nhsmc_ros.mcap_io.writer import BagWriter

    rng = random.Random(seed)
    reader = make_reader(io.BytesIO(buf))
    msgs = list(reader.iter_messages(log_time_order=False))
    states = [i for i, (_, c, _) in enumerate(msgs) if c.topic == "/state"]
    bad = set(rng.sample(states[len(states) // 3:], n))
    out = io.BytesIO()
    path = Path(f"/tmp/.garbage.{os.getpid()}.mcap")
    with BagWriter(path, overwrite=True) as w:
        for i, (schema, channel, m) in enumerate(msgs):
            w.add_topic(channel.topic, schema.name, definition=schema.data,
                        metadata=dict(channel.metadata))
            data = m.data if i not in bad else rng.randbytes(len(m.data))
            w.write(channel.topic, data, m.log_time, m.publish_time)
    out.write(path.read_bytes())
    path.unlink()
    return Case(f"{n} /state payloads are garbage (valid CRCs)", "structural", out.getvalue(),
                own_reference=True)


def flips(buf: bytes, n: int, seed: int) -> list[Case]:
    """`n` single-bit or single-byte flips, spread over every region in turn."""
    rng = random.Random(seed)
    regions = [r for r in Layout.of(buf).regions() if r[2] > r[1]]
    by_kind: dict[str, list[tuple[int, int]]] = {}
    for name, a, b in regions:
        by_kind.setdefault(name, []).append((a, b))
    kinds = sorted(by_kind)
    out = []
    for i in range(n):
        kind = kinds[i % len(kinds)]
        a, b = rng.choice(by_kind[kind])
        pos = rng.randrange(a, b)
        if rng.random() < 0.5:
            bit = rng.randrange(8)
            new, what = buf[pos] ^ (1 << bit), f"bit {bit}"
        else:
            new, what = (buf[pos] + rng.randrange(1, 256)) % 256, "byte"
        out.append(Case(f"{what} flip in {kind} at {pos}", "flip", _flipped(buf, pos, new)))
    return out


def _flipped(buf: bytes, pos: int, new: int) -> Callable[[], bytes]:
    return lambda: buf[:pos] + bytes([new]) + buf[pos + 1:]


def truncations(buf: bytes, n: int, seed: int) -> list[Case]:
    """Cuts at record boundaries (and one byte either side) and at seeded offsets."""
    rng = random.Random(seed)
    bounds = sorted({r[0] for r in Layout.of(buf).records})
    picks = set()
    while len(picks) < n:
        if rng.random() < 0.5:
            picks.add(max(0, rng.choice(bounds) + rng.choice((-1, 0, 1))))
        else:
            picks.add(rng.randrange(len(buf)))
    return [Case(f"truncated to {k} bytes", "truncation", _cut(buf, k)) for k in sorted(picks)]


def _cut(buf: bytes, k: int) -> Callable[[], bytes]:
    return lambda: buf[:k]


def specials() -> list[Case]:
    return [Case(name, "special", special=name) for name in
            ("fifo", "directory", "missing", "dangling symlink", "char device")]


def valid_files(buf: bytes, folder: Path) -> list[Case]:
    """The recording as other writers write it, with the options a valid file may use."""
    import other_writers as ow

    msgs = ow.messages_of(buf)
    cases = [Case(f"other writer: {name}", "valid", make(msgs))
             for name, make in ow.VARIANTS.items()]
    cases.append(Case("other writer: rosbags, zstd per message", "valid",
                      ow.rosbags_zstd(msgs, folder)))
    cases.append(Case("other writer: ros2idl, protobuf, JSON without schema, two types on a "
                      "topic", "valid", ow.write(ow.with_extras(msgs))))
    return cases


def duplicate_files(buf: bytes) -> list[Case]:
    import other_writers as ow

    return [Case("the file three times in a row", "duplicates", buf + buf + buf),
            Case("a chunk after itself", "duplicates", ow.chunk_after_itself(buf))]


def swapped_pages(buf: bytes, n: int, seed: int, page: int = 4096) -> list[Case]:
    """`n` pairs of 4 KiB pages swapped in the recording rewritten in small chunks (so that
    whole chunks move into the span of others)."""
    import other_writers as ow

    small = ow.write(ow.messages_of(buf), chunk_size=1500)
    rng = random.Random(seed)
    pages = len(small) // page
    cases = []
    for _ in range(n):
        a, b = sorted(rng.sample(range(1, pages - 1), 2))
        out = bytearray(small)
        out[a * page:(a + 1) * page], out[b * page:(b + 1) * page] = \
            small[b * page:(b + 1) * page], small[a * page:(a + 1) * page]
        cases.append(Case(f"pages {a} and {b} swapped", "swapped pages", bytes(out),
                          original=small))
    return cases


def all_cases(buf: bytes, n_flips: int, n_truncations: int, seed: int = 1,
              zeros_mb: int = 8, folder: Path | None = None, n_swaps: int = 4) -> list[Case]:
    """Every kind; the valid files of other writers need a `folder` to write in."""
    return [*truncations(buf, n_truncations, seed), *flips(buf, n_flips, seed),
            *structural(buf, zeros_mb), garbage_payloads(buf), *specials(),
            *duplicate_files(buf), *swapped_pages(buf, n_swaps, seed),
            *(valid_files(buf, folder) if folder is not None else [])]


class Bounded(Exception):
    pass


@contextlib.contextmanager
def bounded(seconds: float) -> Iterator[None]:
    def _alarm(signum, frame):
        raise Bounded(f"no answer within {seconds:g} s")

    old = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def run_cli(argv: list[str], bound: float = BOUND_S) -> tuple[int | str, str, str]:
    """(exit code, or 'traceback'/'hang'; stdout; stderr) of `nhsmc argv` in this process."""
    from nhsmc_ros.cli import main

    out, err = io.StringIO(), io.StringIO()
    try:
        with bounded(bound), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code: int | str = main(argv)
    except Bounded as exc:
        return "hang", out.getvalue(), str(exc)
    except BaseException as exc:  # noqa: BLE001 - an escaped exception is the finding
        return "traceback", out.getvalue(), f"{type(exc).__name__}: {exc}"
    return code, out.getvalue(), err.getvalue()


def messages_of(data: bytes) -> Counter:
    """(topic, log time, data) of every message, read by the independent mcap library (from
    the start: its seeking reader needs every channel in the summary, which no writer owes)."""
    from mcap.reader import NonSeekingReader

    reader = NonSeekingReader(io.BytesIO(data), validate_crcs=True)
    return Counter((c.topic, m.log_time, bytes(m.data))
                   for _, c, m in reader.iter_messages(log_time_order=False))


def chunk_messages_of(buf: bytes) -> dict[int, tuple[int, Counter]]:
    """Per chunk offset of an undamaged file: (chunk end, its messages), by the mcap library."""
    from mcap.reader import make_reader
    from mcap.stream_reader import StreamReader, breakup_chunk

    reader = make_reader(io.BytesIO(buf))
    topics = {cid: c.topic for cid, c in reader.get_summary().channels.items()}
    out = {}
    for ix in reader.get_summary().chunk_indexes:
        raw = buf[ix.chunk_start_offset:ix.chunk_start_offset + ix.chunk_length]
        chunk = next(iter(StreamReader(io.BytesIO(raw), skip_magic=True,
                                       emit_chunks=True).records))
        msgs = Counter((topics[r.channel_id], r.log_time, bytes(r.data))
                       for r in breakup_chunk(chunk, validate_crc=True)
                       if type(r).__name__ == "Message")
        out[ix.chunk_start_offset] = (ix.chunk_start_offset + ix.chunk_length, msgs)
    return out


@dataclass
class Reference:
    """The undamaged file's analyze result and per-chunk messages."""

    buf: bytes
    metrics: dict | None
    chunks: dict[int, tuple[int, Counter]]
    messages: Counter

    @classmethod
    def of(cls, buf: bytes, tmp: Path | None = None) -> "Reference":
        """With the analyze result when `tmp` (a folder to write the file to) is given."""
        metrics = None
        if tmp is not None:
            tmp.mkdir(parents=True, exist_ok=True)
            path = tmp / "reference.mcap"
            path.write_bytes(buf)
            code, out, err = run_cli(["analyze", str(path), "--json"])
            assert code == 0 and not err, err
            metrics = _result(json.loads(out))
        return cls(buf, metrics, chunk_messages_of(buf), messages_of(buf))


def _result(metrics: dict) -> dict:
    return {k: v for k, v in metrics.items() if k != "damage"}


def _one_line(err: str) -> bool:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    return len(lines) == 1 and lines[0].startswith("nhsmc")


def judge_analyze(code, out: str, err: str, ref: Reference | None) -> tuple[str, str]:
    if code in ("hang", "traceback"):
        return code, err
    if code == 0:
        try:
            metrics = json.loads(out)
        except ValueError:
            return "bad-json", out[:200]
        if ref is not None and ref.metrics is not None and _result(metrics) == ref.metrics:
            return ("equal, warned" if metrics.get("damage") else "equal"), ""
        if metrics.get("damage") and "warning" in err:
            return "warned", ""
        return "silent-wrong", err[:200]
    if code in (1, 2) and _one_line(err):
        return "refused", err.strip()[:200]
    return "bad-refusal", f"exit {code}: {err[:300]}"


def judge_recover(code, out_file: Path, err: str, damaged: bytes | None, ref: Reference
                  ) -> tuple[str, str]:
    if code in ("hang", "traceback"):
        return code, err
    intact = Counter()
    if damaged is not None:
        for offset, (end, msgs) in ref.chunks.items():  # where damage left it, or moved it
            if damaged[offset:end] == ref.buf[offset:end] or ref.buf[offset:end] in damaged:
                intact.update(msgs)
        intact = Counter(set(intact))  # a chunk held twice still holds its messages once
    if code != 0:
        if not _one_line(err):
            return "bad-refusal", f"exit {code}: {err[:300]}"
        if intact:
            return "lost-intact", f"refused, {sum(intact.values())} intact messages: {err[:200]}"
        return "refused", err.strip()[:200]
    try:
        kept = messages_of(out_file.read_bytes())
    except Exception as exc:  # noqa: BLE001 - an unreadable output is the finding
        return "bad-output", f"{type(exc).__name__}: {exc}"
    missing = intact - kept
    if missing:
        return "lost-intact", f"{sum(missing.values())} of {sum(intact.values())} intact lost"
    invented = set(kept) - set(ref.messages)
    if invented:
        return "invented", f"{len(invented)} messages not in the original"
    twice = sum(n - ref.messages[m] for m, n in kept.items() if n > ref.messages[m])
    if twice:
        return "duplicated", f"{twice} messages kept more often than the original has them"
    return "kept", f"{sum(kept.values())} kept, {sum(intact.values())} intact"


def judge_valid(code, out: str, err: str, ref: Reference, data: bytes, fixed: Path
                ) -> tuple[str, str, str]:
    """A valid file: analyze gives the original's result without damage; recover keeps every
    message and every channel and schema as written."""
    import other_writers as ow

    a = "equal" if code == 0 and _result(json.loads(out)) == ref.metrics and \
        json.loads(out).get("damage") is None else "misjudged"
    if not fixed.exists():
        return a, "not recovered", err[:200]
    try:
        same = messages_of(fixed.read_bytes()) == messages_of(data) and \
            ow.channels_of(fixed.read_bytes()) == ow.channels_of(data)
    except Exception as exc:  # noqa: BLE001 - an unreadable output is the finding
        return a, "bad-output", f"{type(exc).__name__}: {exc}"
    return a, "kept whole" if same else "changed", "" if a == "equal" else (out + err)[:300]


BAD = {"hang", "traceback", "silent-wrong", "bad-json", "bad-refusal", "lost-intact",
       "invented", "bad-output", "duplicated", "misjudged", "not recovered", "changed",
       "not equal"}


def materialise(case: Case, data: bytes | None, folder: Path) -> Path:
    path = folder / "case.mcap"
    if case.special is None:
        path.write_bytes(data or b"")
    elif case.special == "fifo":
        os.mkfifo(path)
    elif case.special == "directory":
        path.mkdir()
    elif case.special == "dangling symlink":
        path.symlink_to(folder / "nowhere.mcap")
    elif case.special == "char device":
        return Path("/dev/zero")
    return path


def run_case(case: Case, ref: Reference, folder: Path) -> Outcome:
    """Both commands on one case; recover of a rewritten whole file is judged against it."""
    folder.mkdir(parents=True, exist_ok=True)
    data = case.data
    path = materialise(case, data, folder)
    own = Reference.of(data) if case.own_reference and data else None
    if case.original is not None:
        ref = Reference.of(case.original, folder / "original")
    code, out, err = run_cli(["analyze", str(path), "--json"])
    fixed = folder / "fixed.mcap"
    if case.kind == "valid" and data is not None:
        a_code, a_out, a_err = code, out, err
        code, out, err = run_cli(["recover", str(path), str(fixed), "--overwrite"])
        a, r, detail = judge_valid(a_code, a_out, a_err + err, ref, data, fixed)
        return Outcome(case.name, case.kind, a, r, detail, ok=a not in BAD and r not in BAD)
    a, a_detail = judge_analyze(code, out, err, ref if case.kind != "special" else None)
    if case.kind == "duplicates" and a != "equal, warned":
        a, a_detail = "not equal", f"analyze gave {a}, not the original's result and a warning"
    code, out, err = run_cli(["recover", str(path), str(fixed), "--overwrite"])
    r, r_detail = judge_recover(code, fixed, err, data, own or ref)
    if r == "refused" and a.startswith("equal"):
        r, r_detail = "lost-intact", "analyze read it whole, recover refused: " + r_detail
    return Outcome(case.name, case.kind, a, r, "; ".join(d for d in (a_detail, r_detail) if d),
                   ok=a not in BAD and r not in BAD)


def shrinking(buf: bytes, folder: Path, command: str, delay: float, size: int) -> Outcome:
    """`nhsmc analyze` or `recover` in a process of its own on a file cut to `size` bytes
    `delay` seconds after the start: a reader may see the file whole, cut, or changing, and
    must answer with a result or one line, never die of a signal (a mapped file that shrinks
    raises SIGBUS)."""
    folder.mkdir(parents=True, exist_ok=True)
    path, fixed = folder / "shrinking.mcap", folder / "fixed.mcap"
    path.write_bytes(buf)
    argv = ["analyze", str(path), "--json"] if command == "analyze" else [
        "recover", str(path), str(fixed), "--overwrite"]
    repo = Path(__file__).resolve().parents[2]
    proc = subprocess.Popen([sys.executable, "-m", "nhsmc_ros.cli", *argv],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONPATH": str(repo)})
    time.sleep(delay)
    os.truncate(path, size)
    try:
        out, err = proc.communicate(timeout=BOUND_S)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        return Outcome(f"{command}, cut to {size} after {delay:.2f} s", "shrinking", "hang",
                       "", ok=False)
    name = f"{command}, cut to {size} bytes after {delay:.2f} s"
    code = proc.returncode
    if code < 0:
        verdict, detail = "killed", f"signal {-code}"
    elif code == 0:
        try:
            json.loads(out) if command == "analyze" else messages_of(fixed.read_bytes())
            verdict, detail = "answered", ""
        except Exception as exc:  # noqa: BLE001 - an unreadable answer is the finding
            verdict, detail = "bad-output", f"{type(exc).__name__}: {exc}"
    elif code in (1, 2) and _one_line(err):
        verdict, detail = "refused", err.strip()[:200]
    else:
        verdict, detail = "bad-refusal", f"exit {code}: {err[-300:]}"
    ok = verdict in ("answered", "refused")
    return Outcome(name, "shrinking", verdict if command == "analyze" else "-",
                   verdict if command == "recover" else "-", detail, ok=ok)


def cleanup(folder: Path) -> None:
    for child in folder.iterdir() if folder.is_dir() else []:
        if child.is_dir() and not child.is_symlink():
            shutil.rmtree(child)
        else:
            child.unlink()
