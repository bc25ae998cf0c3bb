"""Reading test recordings with an independent reader (mcap + mcap-ros2-support)."""

from __future__ import annotations

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def read_decoded(path, topics=None):
    """[(topic, log_time_ns, decoded message)] in log-time order."""
    out = []
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _schema, channel, message, decoded in reader.iter_decoded_messages(
                topics=topics, log_time_order=True):
            out.append((channel.topic, message.log_time, decoded))
    return out


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
