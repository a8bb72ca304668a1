"""CPU use and achieved rates of the installed motor_node, with its physics as the baseline.

Run after ``make build`` in the run-time environment (see ``make env``):

    python -P bench/motor_node_cpu.py [--seconds 8] [ROS args for the node ...]

Starts the node with config/motor.yaml, measures its CPU time (user + system, from
/proc) over a window at rest and one spinning forward (valves +2 mm / -2 mm), reads the
achieved physics and publish rates from /diagnostics, and prints them next to the
baseline measured in the same run: the CPU time the offline integrator needs for the
same simulated time with the same max_step, i.e. what the physics alone costs.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import time
from pathlib import Path

import rclpy
from ament_index_python.packages import get_package_prefix, get_package_share_directory
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from std_msgs.msg import Float64

from airmotor_sim.integrators import FixedStepIntegrator
from airmotor_sim.model import AirMotorModel, ValveCommand
from airmotor_sim.params import MotorParams


def process_cpu_seconds(pid: int) -> float:
    """Return user + system CPU time of a process in s."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def physics_cpu_per_second(command: ValveCommand, seconds: float = 2.0) -> float:
    """Return CPU s per simulated s of the offline integrator at 1 kHz ticks."""
    model = AirMotorModel(MotorParams().validated())
    integrator = FixedStepIntegrator(model, 1e-4)
    state = integrator.advance(model.initial_state(), command, 0.2)
    start = time.process_time()
    for _ in range(int(seconds * 1000)):
        state = integrator.advance(state, command, 1e-3)
    return (time.process_time() - start) / seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=8.0, help='length of each window')
    args, node_args = parser.parse_known_args()
    executable = Path(get_package_prefix('airmotor_sim')) / 'lib/airmotor_sim/motor_node'
    params = Path(get_package_share_directory('airmotor_sim')) / 'config/motor.yaml'
    motor = subprocess.Popen([str(executable), '--ros-args', '--params-file', str(params),
                              *node_args], start_new_session=True,
                             stderr=subprocess.DEVNULL)
    rclpy.init()
    probe = Node('cpu_bench')
    reports: list[dict[str, str]] = []
    probe.create_subscription(DiagnosticArray, '/diagnostics', lambda m: reports.extend(
        {kv.key: kv.value for kv in s.values} for s in m.status
        if s.name.startswith('air_motor')), 10)
    valve_a = probe.create_publisher(Float64, 'valve_a/command', 10)
    valve_b = probe.create_publisher(Float64, 'valve_b/command', 10)

    def window(command: ValveCommand) -> tuple[float, dict[str, str]]:
        spin_until = time.monotonic() + 1.0          # settle, and skip a partial report
        while time.monotonic() < spin_until:
            valve_a.publish(Float64(data=command.valve_a))
            valve_b.publish(Float64(data=command.valve_b))
            rclpy.spin_once(probe, timeout_sec=0.05)
        cpu0, wall0 = process_cpu_seconds(motor.pid), time.monotonic()
        reports.clear()
        while time.monotonic() < wall0 + args.seconds:
            valve_a.publish(Float64(data=command.valve_a))
            valve_b.publish(Float64(data=command.valve_b))
            rclpy.spin_once(probe, timeout_sec=0.05)
        cpu = (process_cpu_seconds(motor.pid) - cpu0) / (time.monotonic() - wall0)
        return cpu, reports[-1] if reports else {}

    try:
        while not reports:
            rclpy.spin_once(probe, timeout_sec=0.1)
        print(f'{"window":<10}{"node CPU":>10}{"physics only":>14}{"physics Hz":>12}'
              f'{"publish Hz":>12}{"late ticks":>12}')
        for name, command in (('at rest', ValveCommand()),
                              ('forward', ValveCommand(0.002, -0.002))):
            cpu, report = window(command)
            baseline = physics_cpu_per_second(command)
            print(f'{name:<10}{cpu:>9.0%} {baseline:>13.0%}'
                  f'{report.get("physics rate [Hz]", "?"):>12}'
                  f'{report.get("publish rate [Hz]", "?"):>12}'
                  f'{report.get("late ticks", "?"):>12}')
    finally:
        probe.destroy_node()
        rclpy.try_shutdown()
        os.killpg(motor.pid, signal.SIGINT)
        motor.wait(timeout=10.0)


if __name__ == '__main__':
    main()
