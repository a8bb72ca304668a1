"""The host's figures beside a benchmark's: the machine, its load, CPU and stolen time,
memory, and the best wall time of a call.

Benchmarks on a shared or virtual machine are only comparable with the state of the
host they ran on, so each bench/ script reports these readings with its figures. They
read /proc and the process's resource usage, which the functional core never does, so
they live in the harness; in the package (not beside the scripts) so that
``python -P bench/NAME.py`` finds them: with -P the script's directory is not on sys.path.
"""

from __future__ import annotations

import os
import platform
import resource
import time
from pathlib import Path
from typing import Callable, TypeVar

from airmotor_sim.physics import jit

T = TypeVar('T')


def machine() -> str:
    """Return a one-line description of the machine and the fast path."""
    return (f'{platform.machine()}, {os.cpu_count()} CPUs, Python '
            f'{platform.python_version()}, numba kernel '
            f'{"compiled" if jit.COMPILED else "NOT compiled (plain Python)"}')


def load_average() -> str:
    """Return the machine's load averages over 1, 5 and 15 minutes, as a phrase."""
    one, five, fifteen = os.getloadavg()
    return f'load average {one:.2f}, {five:.2f}, {fifteen:.2f}'


def best_time(function: Callable[[], T], repeat: int) -> tuple[float, T]:
    """Return the best wall time of ``repeat`` calls and the last result."""
    best, result = float('inf'), None
    for _ in range(repeat):
        start = time.perf_counter()
        result = function()
        best = min(best, time.perf_counter() - start)
    return best, result


def process_cpu_seconds(pid: int) -> float:
    """Return the user + system CPU time of a process in s, from /proc (Linux)."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def machine_cpu_times() -> tuple[int, int]:
    """Return the machine's CPU time so far, all and stolen (by the hypervisor from this
    virtual machine), in clock ticks summed over the CPUs, from /proc/stat (Linux).

    The stolen share of a window, (stolen change) / (all change), is time the machine's
    threads were ready to run and the host ran something else: on a virtual machine,
    lateness that no process on it can see in its own figures or avoid.
    """
    fields = [int(v) for v in Path('/proc/stat').read_text().split('\n', 1)[0].split()[1:9]]
    return sum(fields), fields[7]


def stolen_share(since: tuple[int, int]) -> float:
    """Return the share of the machine's CPU time stolen by the host since ``since``, a
    reading of :func:`machine_cpu_times`."""
    total, stolen = machine_cpu_times()
    return (stolen - since[1]) / max(1, total - since[0])


def peak_rss_mib() -> float:
    """Return the peak resident set size of this process in MiB."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
