"""The standard controller benchmark (issue 19) over DDS, beside the same run offline.

The installed motor_node with config/motor_realistic.yaml and the sensor models of
config/sensors_realistic.yaml (two params files, as a user would give them) and the
installed speed_controller with config/speed_controller.yaml (or ``--controller FILE``),
in real time; this
process plays :data:`airmotor_sim.evaluation.controller_benchmark.BENCHMARK_SCENARIO`:
setpoints on speed_setpoint, the load on load_torque, the supply drop as a parameter
change of motor_node (``supply_pressure``, as ``ros2 param set`` does). The figures are
taken on ``ground_truth/joint_states`` (the true state the sensor models measure), so
they are the offline ones' (``python -m airmotor_sim benchmark-controller``), printed
first as the baseline of the same run; over DDS they include the latency of the
setpoint messages and of the nodes' executors. The air used is not recorded over DDS.
Beside them, the rate at which this process received the controller's valve commands
over the run, against its ``control_rate`` (the tests check the timer's period, not a
rate on the wall clock, which a loaded machine lowers).

Usage (after ``make build``, in the environment of ``make env``; ROS_DOMAIN_ID from the
environment):
    python -P bench/controller.py [--controller FILE.yaml] [--output out/bench/controller.csv]
"""

from __future__ import annotations

import argparse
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
from airmotor_sim.harness.processes import NodeProcess, shipped_config, stopped_afterwards
from airmotor_sim.harness.dds_loop import DRIVER_QOS, ScenarioDriver
from airmotor_sim.interfaces import GROUND_TRUTH_JOINT_STATES, MOTOR_NODE
from airmotor_sim.offline.tables import print_table, write_table_csv

MOTOR = shipped_config('motor_realistic.yaml')
SENSORS = shipped_config('sensors_realistic.yaml')


def offline_rows(controller: Path) -> list[tuple[str, ...]]:
    """The benchmark offline (deterministic), with the same files."""
    node = NodeConfig.from_mapping(node_parameters(MOTOR, SENSORS))
    config = ControllerConfig.from_mapping(read_params_file(controller, 'speed_controller'))
    run = run_driver_loop(load_params(str(MOTOR), []), node, config, BENCHMARK_SCENARIO)
    return figure_rows(benchmark_figures(run))


def dds_rows(context: Context, controller: Path) -> tuple[list[tuple[str, ...]], float]:
    """The benchmark on the installed nodes over DDS, in real time, and the rate of the
    valve commands received over it in Hz."""
    processes = [NodeProcess('motor_node', ['--params-file', str(MOTOR),
                                            '--params-file', str(SENSORS)]),
                 NodeProcess('speed_controller', ['--params-file', str(controller)])]
    driver = ScenarioDriver(context)
    truth: list[tuple[float, float, float]] = []

    def on_truth(message: JointState) -> None:
        stamp = message.header.stamp.sec + message.header.stamp.nanosec * 1e-9
        truth.append((stamp, message.position[0], message.velocity[0]))
    driver.node.create_subscription(JointState, GROUND_TRUTH_JOINT_STATES, on_truth,
                                    DRIVER_QOS)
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
    run = ClosedLoopResult(t, zeros, zeros, data[:, 1], data[:, 2], zeros,
                           load_params(str(MOTOR), []).vanes)
    return figure_rows(benchmark_figures(run)), command_rate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--controller', type=Path,
                        default=shipped_config('speed_controller.yaml'),
                        help="speed_controller's params file (default: the shipped one)")
    parser.add_argument('--output', default='out/bench/controller.csv')
    args = parser.parse_args()
    print(f'speed_controller with {args.controller}')
    offline = offline_rows(args.controller)
    print('offline (python -m airmotor_sim benchmark-controller), the baseline:')
    print_table(COLUMNS, offline)
    context = Context()
    rclpy.init(context=context)
    try:
        over_dds, command_rate = dds_rows(context, args.controller)
    finally:
        rclpy.shutdown(context=context)
    print('over DDS, the installed motor_node and speed_controller in real time:')
    print_table(COLUMNS, over_dds)
    control_rate = read_params_file(args.controller, 'speed_controller').get(
        'control_rate', ControllerConfig().control_rate)
    print(f'valve commands received at {command_rate:.1f} Hz (control_rate '
          f'{control_rate:g} Hz)')
    written = write_table_csv(args.output, ('case', *COLUMNS),
                              [('offline', *row) for row in offline]
                              + [('dds', *row) for row in over_dds])
    print(f'wrote {written}')


if __name__ == '__main__':
    main()
