"""The machine readings the real-time benchmarks report beside their figures."""

from __future__ import annotations

import os
import time

from airmotor_sim.harness.host import machine_cpu_times, stolen_share


def test_machine_cpu_times_advance_in_seconds_and_stolen_time_is_a_share_of_them() -> None:
    start = time.monotonic()
    before = machine_cpu_times()
    deadline = start + 10.0
    while machine_cpu_times()[0] == before[0]:        # the counters tick at USER_HZ
        assert time.monotonic() < deadline, '/proc/stat did not advance in 10 s'
    total, stolen = machine_cpu_times()
    elapsed = time.monotonic() - start
    # CPU time, busy, idle or stolen, cannot run ahead of the wall clock on any CPU (one
    # tick of rounding per CPU). How much of it a loaded host accounts for is no rule of
    # this function; the real-time benchmarks print the stolen share beside their figures.
    tick = 1.0 / os.sysconf('SC_CLK_TCK')
    cpu_seconds = (total - before[0]) * tick
    assert 0.0 < cpu_seconds <= (elapsed + tick) * os.cpu_count()
    assert 0 <= stolen - before[1] <= total - before[0]
    assert 0.0 <= stolen_share(before) <= 1.0
