"""Shared pieces of the benchmarks in bench/: timing, the baseline, the reference solver, tables.

In the package (not beside the scripts) so that `python -P bench/NAME.py` finds it: with
-P the script's directory is not on sys.path.
"""

from __future__ import annotations

import os
import platform
import resource
import time
from pathlib import Path
from typing import Callable, Sequence, TypeVar

import numpy as np

from airmotor_sim.driver.node_config import NodeConfig
from airmotor_sim.offline.simulate import SolverConfig, simulate
from airmotor_sim.offline.tables import write_table_csv
from airmotor_sim.physics import jit
from airmotor_sim.physics.integrators import AdaptiveIntegrator
from airmotor_sim.physics.model import AirMotorModel, ValveCommand
from airmotor_sim.physics.params import MotorParams

T = TypeVar('T')

BASELINE_RTOL = 1e-6
REFERENCE_RTOL = 1e-10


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


def adaptive_run(params: MotorParams, command: ValveCommand, times: np.ndarray,
                 rtol: float) -> np.ndarray:
    """Run solve_ivp (LSODA, events at vane passages); rows (t, omega, p_a)."""
    model = AirMotorModel(params)
    states = AdaptiveIntegrator(model, method='LSODA', rtol=rtol).trajectory(
        model.initial_state(), command, times)
    return np.array([(s.t, s.omega, s.p_a) for s in states])


#: The offline benchmarks' run: 1 s from rest, valve A at +2 mm and B at -2 mm, 1 ms samples.
BENCH_COMMAND = ValveCommand(0.002, -0.002)
BENCH_DURATION = 1.0
BENCH_TIMES = np.arange(1, 1001) * 1e-3


#: The package's solvers the offline benchmarks time, by label: the offline default and
#: the node's integrator at its defaults.
PACKAGE_SOLVERS = {
    'BS3 1e-6 (offline default)': SolverConfig(),
    'RK4 node (max_step 1e-3)': SolverConfig(method='rk4', max_step=NodeConfig().max_step),
}


def package_run(params: MotorParams, solver: SolverConfig) -> np.ndarray:
    """Run the package's simulator over the benchmark run; rows (t, omega, p_a)."""
    result = simulate(params, BENCH_COMMAND, BENCH_DURATION, solver)
    return np.column_stack([result['t'], result['omega'], result['p_a']])[1:]


def run_errors(run: np.ndarray, reference: np.ndarray) -> tuple[float, float]:
    """Return the relative mean-speed error over the second half and max |p_a error| (Pa)."""
    half = run[:, 0] >= BENCH_DURATION / 2
    mean_ref = reference[half, 1].mean()
    return (float(abs(run[half, 1].mean() - mean_ref) / abs(mean_ref)),
            float(np.max(np.abs(run[:, 2] - reference[:, 2]))))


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


def write_csv(path: str | Path, header: Sequence[str], rows: Sequence[Sequence]) -> None:
    """Write a benchmark table as CSV, creating the directory, and say so."""
    print(f'wrote {write_table_csv(path, header, rows)}')


def print_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> None:
    """Print rows of strings as an aligned table."""
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(header)]
    print('  '.join(h.rjust(w) for h, w in zip(header, widths)))
    for row in rows:
        print('  '.join(c.rjust(w) for c, w in zip(row, widths)))
