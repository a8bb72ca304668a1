"""End to end: the installed motor_node and speed_controller run the closed loop, the
installed ``record`` records it, and the bag is read back, summarised and plotted."""

from __future__ import annotations

import signal
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from recording_helpers import read_bag, read_metadata, recorder_running
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from airmotor_sim.harness.processes import start_loop
from airmotor_sim.harness.dds_loop import spin_until
from airmotor_sim.recording.runs import (
    air_consumption,
    load_run,
    overview_figure,
    speed_statistics,
)

SETPOINT = 40.0
HOLD = 1.5             # s recorded after the speed has reached the setpoint
SETPOINT_PERIOD = 0.2  # s between setpoint messages, as a user's script sends them


def _stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec


class Driver:
    """The test's node: sends the setpoint, watches joint_states and /diagnostics."""

    def __init__(self, context) -> None:
        self.node = Node('test_driver', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.speeds: dict[int, float] = {}     # header stamp (ns) -> speed, as received
        self.diagnostics = 0
        self.node.create_subscription(
            JointState, 'joint_states',
            lambda m: self.speeds.setdefault(_stamp_ns(m), m.velocity[0]), 100)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics,
                                      10)
        self.setpoint = self.node.create_publisher(Float64, 'speed_setpoint', 10)
        self._timer = None

    def _on_diagnostics(self, _msg: DiagnosticArray) -> None:
        self.diagnostics += 1

    def send_setpoint(self, value: float) -> None:
        self._timer = self.node.create_timer(
            SETPOINT_PERIOD, lambda: self.setpoint.publish(Float64(data=value)))

    def speed(self) -> float:
        return self.speeds[max(self.speeds)] if self.speeds else float('nan')

    def spin_until(self, condition, timeout: float, what: str) -> None:
        spin_until(self.executor, condition, timeout, what)

    def destroy(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


def test_closed_loop_run_with_the_real_nodes(tmp_path: Path, ros_context) -> None:
    motor, controller = start_loop()
    driver = Driver(ros_context)
    try:
        with recorder_running('-o', 'run', cwd=tmp_path) as stopped:
            # The recorder among joint_states' readers too: its bag then spans the run.
            driver.spin_until(lambda: driver.setpoint.get_subscription_count() == 2
                              and driver.node.count_subscribers('/joint_states') >= 3
                              and len(driver.speeds) > 10, 60.0,
                              'motor_node, speed_controller and the recorder')
            driver.send_setpoint(SETPOINT)
            driver.spin_until(lambda: abs(driver.speed() - SETPOINT) < 0.02 * SETPOINT, 30.0,
                              f'the speed to reach {SETPOINT} rad/s')
            reached_ns = driver.node.get_clock().now().nanoseconds
            # Three 1 Hz reports here: the recorder, which may have matched the motor's
            # /diagnostics a little later than the test, has two of them at least.
            diagnostics = driver.diagnostics
            driver.spin_until(lambda: (driver.node.get_clock().now().nanoseconds - reached_ns
                                       > HOLD * 1e9 and driver.diagnostics >= diagnostics + 3),
                              HOLD + 10.0, 'the hold time and three /diagnostics reports')
    finally:
        codes = {node.name: node.stop(signal.SIGINT, timeout=20.0) for node in (motor, controller)}
        driver.destroy()
    assert stopped.code == 0 and 'Traceback' not in stopped.err, stopped.err
    for name, (code, output) in codes.items():
        assert code == 0, f'{name}: {output}'

    bag = tmp_path / 'run'
    topics = read_bag(bag)
    assert {t: e['type'] for t, e in topics.items()} == {   # nobody sent load_torque
        '/joint_states': 'sensor_msgs/msg/JointState',
        '/chamber_a/pressure': 'sensor_msgs/msg/FluidPressure',
        '/chamber_b/pressure': 'sensor_msgs/msg/FluidPressure',
        '/valve_a/command': 'std_msgs/msg/Float64',
        '/valve_b/command': 'std_msgs/msg/Float64',
        '/speed_setpoint': 'std_msgs/msg/Float64',
        '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
        '/faults': 'std_msgs/msg/String'}, stopped.err
    for topic, entry in topics.items():
        stamps = entry['stamps']
        assert all(b > a for a, b in zip(stamps, stamps[1:])), topic
    headers = [_stamp_ns(m) for m in topics['/joint_states']['messages']]
    assert all(b > a for a, b in zip(headers, headers[1:]))
    # Whatever the test's own subscriber got while the recorder ran is in the bag too
    # (both reliable): nothing lost, however fast the loaded machine let the motor publish
    # (on a loaded machine a few hundred ms of the run may be all the two share).
    during = {stamp for stamp in driver.speeds if headers[0] <= stamp <= headers[-1]}
    assert len(during) > 20 and during <= set(headers)
    # Receive stamps are the recorder's node clock, the same system clock that stamped
    # the headers: every message is received after it was stamped.
    receive = topics['/joint_states']['stamps']
    assert all(r > h for r, h in zip(receive, headers))
    assert {m.data for m in topics['/speed_setpoint']['messages']} == {SETPOINT}
    valve_a = [m.data for m in topics['/valve_a/command']['messages']]
    assert max(valve_a) > 0.0 and max(abs(u) for u in valve_a) <= 0.005   # output_limit
    info = read_metadata(bag)
    assert info['message_count'] == sum(len(e['messages']) for e in topics.values())
    for item in info['topics_with_message_count']:
        assert item['topic_metadata']['offered_qos_profiles'][0]['reliability'] == 1

    run = load_run(bag)
    stats = {s.topic: s for s in run.topic_stats()}
    assert stats['/joint_states'].count == len(headers)
    assert stats['/joint_states'].rate == pytest.approx(
        (len(receive) - 1) / ((receive[-1] - receive[0]) * 1e-9))
    start = info['starting_time']['nanoseconds_since_epoch']
    steady = run.window((reached_ns - start) * 1e-9 + 0.3, None)    # settled by then
    overall, segments = speed_statistics(steady)
    assert overall.mean == pytest.approx(SETPOINT, rel=0.02)
    assert [s.setpoint for s in segments] == [SETPOINT]
    air = air_consumption(run)
    assert air is not None and air.mass > 0.0 and air.rate > 0.0
    fig = overview_figure(run)
    assert [len(ax.get_lines()) for ax in fig.axes] == [2, 2, 2]
