"""Long recordings (issue 27): the sample recording repeated with shifted times (log, publish
and header stamps), written by the independent `mcap` library's Writer in zstd chunks, at
several lengths; for each, `nhsmc analyze --json`'s wall time and peak RSS, and the time to
read and deserialise every message with rosbags' AnyReader and with the mcap library's
ROS 2 decoder (each in a process of its own).

    PYTHONPATH=. python benchmarks/long_recordings.py [--messages 200000 2000000 11000000]
"""

from __future__ import annotations

import argparse
import json
import os
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SAMPLE = ROOT / "bags" / "paper_demo.mcap"
STAMPED = {"sensor_msgs/msg/JointState", "trajectory_msgs/msg/JointTrajectory",
           "nav_msgs/msg/Odometry", "diagnostic_msgs/msg/DiagnosticArray",
           "rcl_interfaces/msg/Log"}
"""Types whose first field is a stamp (a header's or a Time), shifted with the copy."""


def build(path: Path, messages: int) -> int:
    """The sample recording repeated until `messages`; returns the count written."""
    from mcap.writer import CompressionType, Writer

    from nhsmc_ros.mcap_io.bag import Bag

    with Bag(SAMPLE) as bag:
        raw = bag.read()
        schemas, channels, metadata = bag.schemas, bag.channels, bag.section.metadata
    stream = [(int(log), int(pub), topic, data) for topic, td in raw.items()
              for log, pub, data in zip(td.log_ns, td.publish_ns, td.data)]
    stream.sort(key=lambda m: m[0])
    t0, t1 = stream[0][0], stream[-1][0]
    period = t1 - t0 + 1_000_000
    types = {c.topic: schemas[c.schema_id].name for c in channels.values()}
    written = 0
    with path.open("wb") as fh:
        writer = Writer(fh, compression=CompressionType.ZSTD, chunk_size=4 * 1024 * 1024)
        writer.start(profile="ros2", library="nhsmc_ros benchmarks/long_recordings.py")
        ids = {sid: writer.register_schema(s.name, s.encoding, s.data)
               for sid, s in schemas.items()}
        cids = {c.topic: writer.register_channel(c.topic, c.message_encoding,
                                                 ids[c.schema_id], c.metadata)
                for c in channels.values()}
        for name, entries in metadata:
            writer.add_metadata(name, entries)
        copy = 0
        while written < messages:
            shift = copy * period
            for log, pub, topic, data in stream:
                if written >= messages:
                    break
                if types[topic] in STAMPED and copy:
                    sec, nsec = struct.unpack_from("<iI", data, 4)
                    stamp = sec * 1_000_000_000 + nsec + shift
                    data = data[:4] + struct.pack("<iI", *divmod(stamp, 1_000_000_000)) \
                        + data[12:]
                writer.add_message(cids[topic], log + shift, data, pub + shift, written)
                written += 1
            copy += 1
        writer.finish()
    return written


READERS = {
    "rosbags": """
import sys
from pathlib import Path
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
n = 0
with AnyReader([Path(sys.argv[1])], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
    for conn, t, raw in r.messages():
        r.deserialize(raw, conn.msgtype)
        n += 1
print(n)
""",
    "mcap": """
import sys
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
n = 0
with open(sys.argv[1], "rb") as fh:
    for _ in make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
        n += 1
print(n)
""",
}


def timed(argv: list[str]) -> tuple[float, float, str]:
    """Wall time (s), peak RSS (MB) of the process (its own rusage), and its stdout."""
    with tempfile.TemporaryFile("w+") as out:
        t0 = time.perf_counter()
        proc = subprocess.Popen(argv, stdout=out)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode:
            raise SystemExit(f"{argv[:4]} exited {proc.returncode}")
        out.seek(0)
        return wall, usage.ru_maxrss / 1024, out.read()


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--messages", type=int, nargs="+",
                        default=[200_000, 2_000_000, 11_000_000])
    parser.add_argument("--folder", help="where to write the recordings (default: a temporary "
                        "folder, removed)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(dir=args.folder) as tmp:
        rows = []
        for n in args.messages:
            path = Path(tmp) / f"long_{n}.mcap"
            t0 = time.perf_counter()
            count = build(path, n)
            print(f"built {count} messages ({path.stat().st_size / 2**20:.0f} MiB) in "
                  f"{time.perf_counter() - t0:.0f} s", flush=True)
            row: dict = {"messages": count, "mib": path.stat().st_size / 2**20}
            wall, rss, out = timed([sys.executable, "-m", "nhsmc_ros.cli", "analyze", str(path),
                                    "--json"])
            json.loads(out)
            row.update(analyze_s=wall, analyze_rss_mb=rss)
            for name, code in READERS.items():
                wall, rss, out = timed([sys.executable, "-c", code, str(path)])
                assert int(out) == count, (name, out)
                row.update({f"{name}_s": wall, f"{name}_rss_mb": rss})
            row["analyze_vs_rosbags"] = row["analyze_s"] / row["rosbags_s"]
            print(json.dumps(row), flush=True)
            rows.append(row)
            path.unlink()
    print("| messages | file | analyze | its peak RSS | rosbags | mcap | analyze / rosbags |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['messages']:,} | {r['mib']:.0f} MiB | {r['analyze_s']:.2f} s | "
              f"{r['analyze_rss_mb']:.0f} MB | {r['rosbags_s']:.2f} s | {r['mcap_s']:.2f} s | "
              f"{r['analyze_vs_rosbags']:.2f} |")


if __name__ == "__main__":
    main()
