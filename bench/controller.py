"""The standard controller benchmark (issue 19) over DDS, beside the same run offline,
for the shipped speed_controller defaults and for tuned ones, on two motors.

Two motors: config/motor_realistic.yaml with the sensor models of
config/sensors_realistic.yaml (two params files, as a user would give them), and the
paper's motor, config/motor.yaml (ideal sensors). Two controllers on each: the shipped
config/speed_controller.yaml, and one tuned for that motor by
``python -m airmotor_sim tune-controller`` (``--tuned-realistic`` / ``--tuned-paper``
FILE; without, this script runs the tuner first, its time printed, and writes the file
to out/bench/). For each pair the installed motor_node and speed_controller run in real
time and this process plays
:data:`airmotor_sim.evaluation.controller_benchmark.BENCHMARK_SCENARIO`: setpoints on
speed_setpoint, the load on load_torque, the supply drop as a parameter change of
motor_node (``supply_pressure``, as ``ros2 param set`` does). The figures are taken on
the true state (``ground_truth/joint_states`` with sensor models, ``joint_states``
without), so they are the offline ones' (``python -m airmotor_sim benchmark-controller``,
printed first as the baseline of the same run); over DDS they include the latency of
the messages and of the nodes' executors. The air used is not recorded over DDS.
Beside them: the rate at which this process received the controller's valve commands,
against its ``control_rate`` (the tests check the timer's period, not a rate on the wall
clock, which a loaded machine lowers), and the latency of joint_states from its stamp
(less the sensor delay) to this process's callback, which the tuner's model of the DDS
loop takes (:data:`airmotor_sim.evaluation.runners.DDS_LATENCY`).

On cores shared with other work the nodes' timers and ticks come late by milliseconds
and the figures over DDS with them; ``--priority N`` runs motor_node's physics thread
(``physics_priority``) and speed_controller (``chrt -f``) on SCHED_FIFO, as on a test
bench.

Usage (after ``make build``, in the environment of ``make env``; ROS_DOMAIN_ID from the
environment):
    python -P bench/controller.py [--tuned-realistic FILE] [--tuned-paper FILE]
        [--priority N] [--output out/bench/controller.csv]
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rclpy
from rcl_interfaces.srv import SetParameters
from rclpy.context import Context
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from airmotor_sim.cli import load_params
from airmotor_sim.config_schema import read_params_file
from airmotor_sim.control.speed_loop import ControllerConfig
from airmotor_sim.driver.node_config import NodeConfig, node_parameters
from airmotor_sim.evaluation.controller_benchmark import (
    BENCHMARK_SCENARIO,
    COLUMNS,
    benchmark_figures,
    figure_rows,
)
from airmotor_sim.evaluation.runners import ClosedLoopResult, run_driver_loop
from airmotor_sim.evaluation.tuner import Plant, params_file_text, tune
from airmotor_sim.harness.dds_loop import DRIVER_QOS, ScenarioDriver
from airmotor_sim.harness.host import load_average, machine
from airmotor_sim.harness.processes import NodeProcess, shipped_config, stopped_afterwards
from airmotor_sim.interfaces import GROUND_TRUTH_JOINT_STATES, JOINT_STATES, MOTOR_NODE
from airmotor_sim.offline.cluster import RunPool
from airmotor_sim.offline.tables import print_table, write_table_csv
from airmotor_sim.physics.params import MotorParams

DEFAULT = shipped_config('speed_controller.yaml')


@dataclass(frozen=True)
class Motor:
    """A motor of the benchmark: its name and params files (motor first)."""

    name: str
    files: tuple[Path, ...]

    @property
    def node(self) -> NodeConfig:
        """motor_node's settings of the files (the sensor models)."""
        return NodeConfig.from_mapping(node_parameters(*self.files))

    @property
    def params(self) -> MotorParams:
        """The model's parameters of the files."""
        return load_params([str(f) for f in self.files], [])


MOTORS = (Motor('realistic', (shipped_config('motor_realistic.yaml'),
                              shipped_config('sensors_realistic.yaml'))),
          Motor('paper', (shipped_config('motor.yaml'),)))


def offline_rows(motor: Motor, controller: Path) -> list[tuple[str, ...]]:
    """The benchmark offline (deterministic), with the same files."""
    config = ControllerConfig.from_mapping(read_params_file(controller, 'speed_controller'))
    run = run_driver_loop(motor.params, motor.node, config, BENCHMARK_SCENARIO)
    return figure_rows(benchmark_figures(run))


def dds_rows(context: Context, motor: Motor, controller: Path, priority: int = 0
             ) -> tuple[list[tuple[str, ...]], float, np.ndarray]:
    """The benchmark on the installed nodes over DDS, in real time; the rate of the
    valve commands received over it in Hz, and the latencies of joint_states in s.
    ``priority`` > 0: motor_node's physics thread and the whole speed_controller on
    SCHED_FIFO at that priority (``physics_priority``, ``chrt``)."""
    motor_args = [arg for path in motor.files for arg in ('--params-file', str(path))]
    realtime = ['-p', f'physics_priority:={priority}'] if priority else []
    processes = [NodeProcess('motor_node', [*motor_args, *realtime]),
                 NodeProcess('speed_controller', ['--params-file', str(controller)],
                             prefix=['chrt', '-f', str(priority)] if priority else ())]
    driver = ScenarioDriver(context)
    node = motor.node
    truth: list[tuple[float, float, float]] = []
    arrivals: list[float] = []

    def on_truth(message: JointState) -> None:
        stamp = message.header.stamp.sec + message.header.stamp.nanosec * 1e-9
        truth.append((stamp, message.position[0], message.velocity[0]))

    def on_state(message: JointState) -> None:
        stamp = message.header.stamp.sec + message.header.stamp.nanosec * 1e-9
        arrivals.append(driver.node.get_clock().now().nanoseconds * 1e-9 - stamp
                        - node.sensor_delay)
    driver.node.create_subscription(JointState, JOINT_STATES, on_state, DRIVER_QOS)
    driver.node.create_subscription(
        JointState, GROUND_TRUTH_JOINT_STATES if node.sensors_on else JOINT_STATES,
        on_truth, DRIVER_QOS)
    parameters = driver.node.create_client(SetParameters, f'/{MOTOR_NODE}/set_parameters')
    with stopped_afterwards(processes):
        try:
            driver.wait_for_loop(timeout=60.0)
            assert parameters.wait_for_service(timeout_sec=10.0), 'motor_node parameters'
            start = driver.now()
            for event in BENCHMARK_SCENARIO.events:
                driver.spin_until(lambda at=event.time: driver.now() - start >= at,
                                  event.time + 10.0, f'the event at {event.time:g} s')
                driver.set_inputs(event.setpoint, event.load_torque)
                if event.supply_pressure is not None:
                    parameters.call_async(SetParameters.Request(parameters=[
                        Parameter('supply_pressure', value=event.supply_pressure)
                        .to_parameter_msg()]))
            end = BENCHMARK_SCENARIO.duration
            driver.spin_until(lambda: bool(truth) and truth[-1][0] - start >= end,
                              end + 10.0, 'the end of the scenario')
        finally:
            driver.destroy()
    received = [t for t, _ in driver.commands if t >= start]
    command_rate = (len(received) - 1) / (received[-1] - received[0])
    data = np.array([row for row in truth if row[0] >= start])
    t = data[:, 0] - start
    zeros = np.zeros_like(t)
    run = ClosedLoopResult(t, zeros, zeros, data[:, 1], data[:, 2], zeros, motor.params.vanes)
    return figure_rows(benchmark_figures(run)), command_rate, np.array(arrivals)


def tuned_file(motor: Motor, given: Path | None, directory: Path) -> Path:
    """The tuned file given, or one the tuner writes now (its time printed)."""
    if given is not None:
        return given
    began = time.monotonic()
    start = ControllerConfig.from_mapping(read_params_file(DEFAULT, 'speed_controller'))
    with RunPool() as pool:
        result = tune(Plant(motor.params, motor.node), start, pool)
    path = directory / f'speed_controller_{motor.name}.yaml'
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(params_file_text(result, [f'tuned for {motor.name} by bench/controller.py']))
    print(f'tuned for {motor.name} in {time.monotonic() - began:.0f} s '
          f'({result.evaluations} settings, on {pool.where}): {path}', flush=True)
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--tuned-realistic', type=Path, metavar='FILE',
                        help='tuned params file of the realistic motor (default: tune now)')
    parser.add_argument('--tuned-paper', type=Path, metavar='FILE',
                        help="tuned params file of the paper's motor (default: tune now)")
    parser.add_argument('--priority', type=int, default=0, metavar='N',
                        help="SCHED_FIFO priority of motor_node's physics thread and of "
                             'speed_controller (as on a test bench; needs CAP_SYS_NICE; '
                             'default 0: normal scheduling)')
    parser.add_argument('--output', default='out/bench/controller.csv')
    args = parser.parse_args()
    given = {'realistic': args.tuned_realistic, 'paper': args.tuned_paper}
    directory = Path(args.output).parent
    csv_rows = []
    print(machine())
    context = Context()
    rclpy.init(context=context)
    try:
        for motor in MOTORS:
            tuned = tuned_file(motor, given[motor.name], directory)
            for label, controller in (('default', DEFAULT), ('tuned', tuned)):
                title = f"{' + '.join(f.name for f in motor.files)}, {label} controller"
                offline = offline_rows(motor, controller)
                print(f'{title} ({controller}), offline, the baseline:')
                print_table(COLUMNS, offline)
                over_dds, command_rate, latency = dds_rows(context, motor, controller,
                                                             args.priority)
                print(f'{title}, over DDS (the installed nodes in real time'
                      + (f', on SCHED_FIFO {args.priority}' if args.priority else '') + '):')
                print_table(COLUMNS, over_dds)
                control_rate = read_params_file(controller, 'speed_controller').get(
                    'control_rate', ControllerConfig().control_rate)
                print(f'valve commands received at {command_rate:.1f} Hz (control_rate '
                      f'{control_rate:g} Hz); latency of joint_states to this process: '
                      f'median {np.median(latency) * 1e3:.2f} ms, 95 % within '
                      f'{np.percentile(latency, 95) * 1e3:.2f} ms; {load_average()}', flush=True)
                csv_rows += [(motor.name, label, 'offline', *row) for row in offline]
                csv_rows += [(motor.name, label, 'dds', *row) for row in over_dds]
    finally:
        rclpy.shutdown(context=context)
    written = write_table_csv(args.output, ('motor', 'controller', 'loop', *COLUMNS), csv_rows)
    print(f'wrote {written}')


if __name__ == '__main__':
    sys.exit(main())
