"""The machine readings the real-time benchmarks report beside their figures."""

from __future__ import annotations

import os
import time

from airmotor_sim.harness.host import machine_cpu_times, stolen_share


def test_machine_cpu_times_advance_by_the_wall_time_on_every_cpu() -> None:
    before, start = machine_cpu_times(), time.monotonic()
    time.sleep(0.5)
    total, stolen = machine_cpu_times()
    elapsed = time.monotonic() - start
    # Every CPU's time, busy, idle or stolen, advances with the wall clock.
    cpu_seconds = (total - before[0]) / os.sysconf('SC_CLK_TCK')
    assert 0.8 * elapsed * os.cpu_count() < cpu_seconds < 1.2 * elapsed * os.cpu_count()
    assert 0 <= stolen - before[1] <= total - before[0]
    assert 0.0 <= stolen_share(before) <= 1.0
