"""Open-loop demo: start motor_node, drive its valves for a few seconds, print what it sends.

``python -m airmotor_sim.demo`` (what ``make demo`` runs) starts the installed
``motor_node`` executable with the shipped ``config/motor.yaml``, as ``ros2 run`` would,
then runs three phases of constant valve commands (forward, valves closed, reverse),
printing the rotor speed and the chamber pressures it receives on ``joint_states`` and
``chamber_*/pressure`` four times a second, and the node's own figures from
``/diagnostics`` at the end. It stops the node with SIGINT and returns its exit code.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import rclpy
from ament_index_python.packages import get_package_prefix, get_package_share_directory
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import Float64

#: (name, valve A, valve B, duration): spool displacements in m, duration in s.
PHASES = (('forward', 0.002, -0.002, 1.5), ('closed', 0.0, 0.0, 1.0),
          ('reverse', -0.002, 0.002, 1.5))
PRINT_INTERVAL = 0.25


class OpenLoopDriver(Node):
    """Publishes constant valve commands and keeps the latest motor outputs."""

    def __init__(self) -> None:
        super().__init__('open_loop_demo')
        self.valve_a = self.create_publisher(Float64, 'valve_a/command', 10)
        self.valve_b = self.create_publisher(Float64, 'valve_b/command', 10)
        self.joint: JointState | None = None
        self.pressures = [math.nan, math.nan]
        self.diagnostics: dict[str, str] = {}
        self.create_subscription(JointState, 'joint_states', self._on_joint, 10)
        self.create_subscription(FluidPressure, 'chamber_a/pressure',
                                 lambda m: self._on_pressure(0, m), 10)
        self.create_subscription(FluidPressure, 'chamber_b/pressure',
                                 lambda m: self._on_pressure(1, m), 10)
        self.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 10)

    def _on_joint(self, message: JointState) -> None:
        self.joint = message

    def _on_pressure(self, index: int, message: FluidPressure) -> None:
        self.pressures[index] = message.fluid_pressure

    def _on_diagnostics(self, message: DiagnosticArray) -> None:
        for status in message.status:
            if status.name.startswith('air_motor'):
                self.diagnostics = {kv.key: kv.value for kv in status.values}

    def command(self, valve_a: float, valve_b: float) -> None:
        """Publish one command to each valve (m)."""
        self.valve_a.publish(Float64(data=valve_a))
        self.valve_b.publish(Float64(data=valve_b))


def spin_for(node: Node, seconds: float) -> None:
    """Process callbacks for ``seconds`` of wall time."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.01)


def run(driver: OpenLoopDriver) -> None:
    """Run the phases, printing the motor's outputs."""
    print(f"{'t [s]':>6} {'phase':<8} {'speed [rad/s]':>13} {'[rpm]':>7} "
          f"{'p_a [kPa]':>9} {'p_b [kPa]':>9} {'torque [N m]':>12}")
    start = time.monotonic()
    for name, valve_a, valve_b, duration in PHASES:
        end = time.monotonic() + duration
        while time.monotonic() < end:
            driver.command(valve_a, valve_b)     # repeated: the watchdog wants them
            spin_for(driver, PRINT_INTERVAL)
            joint = driver.joint
            print(f'{time.monotonic() - start:6.2f} {name:<8} {joint.velocity[0]:13.2f} '
                  f'{joint.velocity[0] * 30 / math.pi:7.0f} {driver.pressures[0] / 1e3:9.1f} '
                  f'{driver.pressures[1] / 1e3:9.1f} {joint.effort[0]:12.3f}')
    spin_for(driver, 1.0)                         # one more /diagnostics
    figures = driver.diagnostics
    if figures:
        print('motor_node reports: physics {} Hz, publish {} Hz, late ticks {}, '
              'air supplied {} kg'.format(figures.get('physics rate [Hz]'),
                                          figures.get('publish rate [Hz]'),
                                          figures.get('late ticks'),
                                          figures.get('air supplied [kg]')))


def main() -> int:
    """Start motor_node, drive it open loop, stop it; return its exit code."""
    executable = Path(get_package_prefix('airmotor_sim')) / 'lib' / 'airmotor_sim' / 'motor_node'
    params = Path(get_package_share_directory('airmotor_sim')) / 'config' / 'motor.yaml'
    print(f'starting {executable} --ros-args --params-file {params}')
    motor = subprocess.Popen([str(executable), '--ros-args', '--params-file', str(params)],
                             start_new_session=True)
    rclpy.init()
    driver = OpenLoopDriver()
    try:
        deadline = time.monotonic() + 30.0
        while driver.joint is None:
            if time.monotonic() > deadline or motor.poll() is not None:
                print('motor_node did not come up', file=sys.stderr)
                return 1
            rclpy.spin_once(driver, timeout_sec=0.1)
        run(driver)
    except KeyboardInterrupt:
        pass
    finally:
        driver.destroy_node()
        rclpy.try_shutdown()
        if motor.poll() is None:
            os.killpg(motor.pid, signal.SIGINT)
        try:
            code = motor.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            os.killpg(motor.pid, signal.SIGKILL)
            code = motor.wait()
        print(f'motor_node stopped with exit code {code}')
    return code


if __name__ == '__main__':
    sys.exit(main())
