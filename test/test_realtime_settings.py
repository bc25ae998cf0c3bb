"""nhsmc_ros.realtime without ROS: the PM QoS request (cpu_dma_latency) written and held, or
one warning naming the fix; the settings read from parameter values."""

from __future__ import annotations

import os
import struct

from nhsmc_ros.core.node_params import REALTIME_PARAMS
from nhsmc_ros.realtime import RealtimeReport, RealtimeSettings, hold_dma_latency


def test_the_request_is_written_as_the_kernel_reads_it_and_held_open(tmp_path):
    device = tmp_path / "cpu_dma_latency"
    device.write_bytes(b"")
    report = RealtimeReport()
    hold_dma_latency(0, report, device)
    assert device.read_bytes() == struct.pack("i", 0)  # a native s32, as cyclictest writes
    assert report.dma_latency_us == 0 and not report.warnings
    assert report.said == "normal priority, idle wake-up <= 0 us"
    held = [fd for fd in os.listdir("/proc/self/fd")
            if os.path.realpath(f"/proc/self/fd/{fd}") == str(device)]
    assert len(held) == 1  # the kernel drops the request when its file is closed


def test_a_device_that_cannot_be_opened_gives_one_warning_naming_the_fix(tmp_path):
    report = RealtimeReport()
    hold_dma_latency(0, report, tmp_path / "missing" / "cpu_dma_latency")
    assert report.dma_latency_us == -1 and report.said == "normal priority"
    [warning] = report.warnings
    assert warning.startswith("cpu_dma_latency 0 not applied: ")
    assert "No such file or directory" in warning and "udev rule" in warning


def test_the_settings_come_from_the_declared_parameters():
    defaults = {spec.name: spec.default for spec in REALTIME_PARAMS}
    assert RealtimeSettings.from_values(defaults) == RealtimeSettings(50, False, (), -1)
    assert RealtimeSettings.from_values({**defaults, "cpu_dma_latency": 0}).cpu_dma_latency == 0
