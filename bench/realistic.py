"""Benchmark of issue 16: the realistic profile (every real-motor option on) against the
paper's motor, offline and in motor_node.

Offline, 1 s from rest with valve A at +2 mm and valve B at -2 mm, sampled every 1 ms,
for config/motor.yaml and config/motor_realistic.yaml: the package's simulator at the
offline default (BS3 under error control) and with the node's integrator, against the
baseline of the same run,
scipy.integrate.solve_ivp (LSODA, rtol 1e-6, events at the vane passages) over the
same right-hand side; errors against the same solver at rtol 1e-10. Target: at least
10x the baseline with every element on.

In real time: the installed motor_node with each file, valves held at +/-2 mm (50 Hz
from this process) for ``--seconds``: CPU share of one core of the node process (user +
system, /proc). Target: the realistic profile within 1.5x of the paper motor's CPU,
both measured in the same run.

Usage (after ``make build``, in the environment of ``make env``):
    python -P bench/realistic.py [--seconds 10] [--output out/bench/realistic.csv]
"""

from __future__ import annotations

import argparse
import time

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import Float64

from airmotor_sim.cli import load_params
from airmotor_sim.harness.host import best_time, machine, process_cpu_seconds
from airmotor_sim.harness.processes import NodeProcess, shipped_config
from airmotor_sim.interfaces import VALVE_A_COMMAND, VALVE_B_COMMAND
from airmotor_sim.offline.accuracy import (
    BASELINE_RTOL,
    BENCH_COMMAND,
    BENCH_DURATION,
    BENCH_TIMES,
    PACKAGE_SOLVERS,
    REFERENCE_RTOL,
    adaptive_run,
    package_run,
    run_errors,
)
from airmotor_sim.offline.simulate import SolverConfig
from airmotor_sim.offline.tables import print_table, write_table_csv

PROFILES = ('motor.yaml', 'motor_realistic.yaml')


def offline_rows(repeat: int) -> list[tuple]:
    rows = []
    for name in PROFILES:
        params = load_params(str(shipped_config(name)), [])
        package_run(params, SolverConfig())                  # compile outside the timing
        reference = adaptive_run(params, BENCH_COMMAND, BENCH_TIMES, REFERENCE_RTOL)
        t_base, baseline = best_time(
            lambda: adaptive_run(params, BENCH_COMMAND, BENCH_TIMES, BASELINE_RTOL), repeat)
        runs = [(f'solve_ivp LSODA {BASELINE_RTOL:g}', t_base, baseline)]
        for label, solver in PACKAGE_SOLVERS.items():
            wall, run = best_time(lambda solver=solver: package_run(params, solver), repeat)
            runs.append((label, wall, run))
        rows += [(name, solver, wall / BENCH_DURATION * 1e3, t_base / wall,
                  *run_errors(run, reference)) for solver, wall, run in runs]
    return rows


def node_cpu(name: str, seconds: float) -> float:
    """CPU share of one core of motor_node running ``name`` with the valves held open."""
    motor = NodeProcess('motor_node', ['--params-file', str(shipped_config(name))])
    context = Context()
    rclpy.init(context=context)
    node = Node('realistic_bench', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    valves = [node.create_publisher(Float64, topic, 10)
              for topic in (VALVE_A_COMMAND, VALVE_B_COMMAND)]

    def hold() -> None:
        for publisher, value in zip(valves, (BENCH_COMMAND.valve_a, BENCH_COMMAND.valve_b)):
            publisher.publish(Float64(data=value))
    node.create_timer(0.02, hold)
    try:
        deadline = time.monotonic() + 60.0
        while valves[0].get_subscription_count() == 0:      # up, kernels loaded
            if time.monotonic() > deadline:
                raise TimeoutError(f'motor_node with {name} did not come up')
            executor.spin_once(timeout_sec=0.05)
        end = time.monotonic() + 2.0                         # past the start transient
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        cpu0, wall0 = process_cpu_seconds(motor.process.pid), time.monotonic()
        while time.monotonic() < wall0 + seconds:
            executor.spin_once(timeout_sec=0.05)
        return (process_cpu_seconds(motor.process.pid) - cpu0) / (time.monotonic() - wall0)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
        motor.stop()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=10.0)
    parser.add_argument('--repeat', type=int, default=3)
    parser.add_argument('--output', default='out/bench/realistic.csv')
    args = parser.parse_args()
    print(f'{machine()}; best of {args.repeat}')
    header = ('profile', 'solver', 'wall_ms_per_sim_s', 'speedup_vs_baseline',
              'mean_speed_rel_error', 'max_p_a_error_Pa')
    rows = offline_rows(args.repeat)
    print_table(header, [(p, s, f'{w:.2f}', f'{x:.1f}x', f'{e:.1e}', f'{d:.1f}')
                         for p, s, w, x, e, d in rows])
    cpu = {name: node_cpu(name, args.seconds) for name in PROFILES}
    ratio = cpu[PROFILES[1]] / cpu[PROFILES[0]]
    print_table(('profile', 'motor_node CPU [% of a core]'),
                [(name, f'{100 * share:.1f}') for name, share in cpu.items()])
    print(f'realistic / paper CPU: {ratio:.2f} (target <= 1.5)')
    written = write_table_csv(args.output, header + ('node_cpu_share',),
                              [row + (cpu[row[0]],) for row in rows])
    print(f'wrote {written}')


if __name__ == '__main__':
    main()
