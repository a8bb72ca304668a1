"""motor_node in-process: a real node and a probe node on one executor spun by the test."""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Iterator

import numpy as np
import pytest
from builtin_interfaces.msg import Time as TimeMsg
from node_harness import (
    QOS,
    Probe,
    diagnostic_values,
    spin_until,
    stamp_seconds,
)
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from airmotor_sim.config_schema import ParameterError, read_params_file
from airmotor_sim.driver.diagnostics import LOOP_BATCHED
from airmotor_sim.driver.motor_parameters import MotorNodeParameters
from airmotor_sim.driver.pacing import PHYSICS_TIME_SLICE_NS, time_slice
from airmotor_sim.harness.processes import installed_executable, shipped_config
from airmotor_sim.interfaces import MOTOR_NODE
from airmotor_sim.offline.simulate import simulate, summarize
from airmotor_sim.physics.model import ValveCommand
from airmotor_sim.ros.motor_node import MotorNode

FORWARD = (0.002, -0.002)
REVERSE = (-0.002, 0.002)


class Rig:
    """motor_node started from config/motor.yaml plus ``-p`` overrides, and a probe."""

    def __init__(self, context, *overrides: str) -> None:
        args = ['--ros-args', '--params-file', str(shipped_config('motor.yaml'))]
        for item in overrides:
            args += ['-p', item]
        self.executor = SingleThreadedExecutor(context=context)
        self.motor = MotorNode(context=context, cli_args=args)
        self.executor.add_node(self.motor)
        self.probe = Probe(context, self.executor)
        self.probe.wait_for_subscribers()

    def close(self) -> None:
        self.executor.shutdown()
        self.motor.destroy_node()
        self.probe.node.destroy_node()


@pytest.fixture
def rig(ros_context, request) -> Iterator[Rig]:
    overrides = getattr(request, 'param', ())
    rig = Rig(ros_context, *overrides)
    yield rig
    rig.close()


def offline_speed(command: tuple[float, float], **changes: object) -> float:
    values = read_params_file(shipped_config('motor.yaml'))
    params = MotorNodeParameters.model_from_mapping({**values, **changes})
    return summarize(simulate(params, ValveCommand(*command), 1.0))['mean_speed']


def test_joint_states_and_pressures_arrive_at_the_publish_rate(rig: Rig) -> None:
    probe = rig.probe
    samples = probe.wait_for_samples(1.0)
    # Publications at publish_rate 100 Hz, judged on the node's own stamps: the typical
    # interval is the publish period (late ticks on a loaded machine stretch a few).
    intervals = np.diff([stamp_seconds(m) for m in samples])
    assert np.median(intervals) == pytest.approx(0.01, rel=0.1)
    # Each topic is matched by discovery on its own, so the first messages of one may
    # precede the others'; from the first stamp all three have, they must agree one to
    # one. New messages keep arriving: compare the joint_states received so far.
    joint = [stamp_seconds(m) for m in probe.joint_states]
    def caught_up() -> bool:
        topics = (probe.pressure_a, probe.pressure_b)
        return all(topics) and min(stamp_seconds(p[-1]) for p in topics) >= joint[-1]

    spin_until(rig.executor, caught_up, 5.0, 'the pressures of the joint_states received so far')
    start = max(stamp_seconds(topic[0]) for topic in
                (probe.joint_states, probe.pressure_a, probe.pressure_b))
    joint_stamps = [t for t in joint if t >= start]
    assert len(joint_stamps) > 50
    for pressures in (probe.pressure_a, probe.pressure_b):
        stamps = [stamp_seconds(m) for m in pressures if stamp_seconds(m) >= start]
        assert stamps[:len(joint_stamps)] == joint_stamps
        assert all(m.variance == 0.0 for m in pressures)
    message = samples[-1]
    assert list(message.name) == ['rotor_joint']
    assert list(message.position) == [0.0] and list(message.velocity) == [0.0]
    assert probe.pressure_a[-1].fluid_pressure == pytest.approx(101325.0)


def test_the_loop_ticks_per_publication_and_takes_the_inputs_it_subscribes(rig: Rig) -> None:
    probe = rig.probe
    probe.hold(*FORWARD)
    # The inputs are the node's subscriptions in the graph, which no executor runs: the
    # physics thread takes their messages (and they act: the rotor turns).
    inputs = {'/valve_a/command', '/valve_b/command', '/load_torque'}
    spin_until(rig.executor, lambda: inputs <= {name for name, _ in (
        probe.node.get_subscriber_names_and_types_by_node(MOTOR_NODE, '/'))},
        10.0, "the motor's input subscriptions in the graph")
    assert not inputs & {sub.topic_name for sub in rig.motor.subscriptions}
    status = probe.latest_diagnostics(
        lambda s: float(diagnostic_values(s)['velocity [rad/s]']) > 10.0, 20.0,
        'the rotor to turn')
    values = diagnostic_values(status)
    assert values['loop'] == LOOP_BATCHED
    # About one tick per publication in the same window (a window's edges may split a
    # tick from its publication), not one per period: both rates fall alike when ticks
    # are late on a loaded machine.
    publish_rate = float(values['publish rate [Hz]'])
    assert 0.9 * publish_rate <= float(values['loop rate [Hz]']) <= 1.5 * publish_rate
    assert float(values['loop rate setting [Hz]']) == 100.0
    assert float(values['physics rate [Hz]']) == pytest.approx(1000.0, rel=0.02)
    # On normal scheduling, with the short time slices it asked the kernel for.
    assert time_slice(rig.motor._physics.native_id) == PHYSICS_TIME_SLICE_NS


def test_forward_and_reverse_speeds_match_the_offline_simulator(rig: Rig) -> None:
    expected = {command: offline_speed(command) for command in (FORWARD, REVERSE)}
    probe = rig.probe
    probe.hold(*FORWARD)
    probe.wait_for_samples(0.4)                          # spin-up takes about 0.05 s
    forward = probe.mean_speed(0.4)
    probe.hold(*REVERSE)
    probe.wait_for_samples(0.5)
    reverse = probe.mean_speed(0.4)
    assert forward == pytest.approx(expected[FORWARD], rel=0.02)
    assert reverse == pytest.approx(expected[REVERSE], rel=0.02)
    assert reverse < -50.0
    assert probe.joint_states[-1].effort[0] < 0.0       # drive torque backwards


def test_reset_service_returns_to_the_initial_state_with_valves_closed(rig: Rig) -> None:
    probe = rig.probe
    probe.hold(*FORWARD)
    probe.wait_for_samples(0.2)
    assert probe.joint_states[-1].velocity[0] > 30.0
    probe.hold(None)
    client = probe.node.create_client(Trigger, 'air_motor/reset')
    assert client.wait_for_service(timeout_sec=5.0)
    future = client.call_async(Trigger.Request())
    spin_until(rig.executor, future.done, 5.0, 'the reset response')
    assert future.result().success
    assert 'valves closed' in future.result().message
    after = probe.wait_for_samples(0.3)[-20:]     # the last 0.2 s
    assert all(m.position[0] == 0.0 and m.velocity[0] == 0.0 for m in after)
    assert probe.pressure_a[-1].fluid_pressure == pytest.approx(101325.0)
    assert probe.pressure_b[-1].fluid_pressure == pytest.approx(101325.0)


@pytest.mark.parametrize('rig', [('command_timeout:=0.2',)], indirect=True)
def test_watchdog_closes_the_valves_and_a_command_resumes(rig: Rig) -> None:
    probe = rig.probe
    probe.hold(*FORWARD)
    probe.wait_for_samples(0.3)
    probe.hold(None)
    status = probe.latest_diagnostics(lambda s: s.level == b'\x01', 5.0,
                                      'a WARN status from the watchdog')
    values = diagnostic_values(status)
    assert 'watchdog' in status.message and values['watchdog'].startswith('tripped')
    assert values['valve_a [m]'] == values['valve_b [m]'] == '0'
    assert float(values['last valve command age [s]']) > 0.2
    spin_until(rig.executor, lambda: probe.joint_states[-1].velocity[0] == 0.0, 5.0,
               'the rotor to stop with both valves closed')
    probe.hold(*FORWARD)
    spin_until(rig.executor, lambda: probe.joint_states[-1].velocity[0] > 30.0, 5.0,
               'the rotor to spin again after a new command')


#: A `ros2 topic pub` line of the README for a Float64 topic: rate (or --once), topic, value.
TOPIC_PUB = re.compile(r'ros2 topic pub (-r \d+|--once) (\S+) std_msgs/msg/Float64 '
                       r'"\{data: ([-+0-9.e]+)\}"')


def readme_commands() -> list[tuple[float, str, float]]:
    """The `ros2 topic pub` lines of the README's "Commanding it by hand": rate, topic, value."""
    text = (Path(__file__).resolve().parents[1] / 'README.md').read_text()
    section = text[text.index('### Commanding it by hand'):text.index('### Parameters')]
    return [(float(rate.removeprefix('-r ')), topic, float(value))
            for rate, topic, value in TOPIC_PUB.findall(section)]


def publish_like_topic_pub(rig: Rig, once: bool) -> list:
    """Publish the README's lines as `ros2 topic pub` would: at their rate, or once each."""
    node = rig.probe.node
    timers = []
    for rate, topic, value in readme_commands():
        publisher = node.create_publisher(Float64, topic, QOS)
        spin_until(rig.executor, lambda p=publisher: p.get_subscription_count() > 0, 10.0,
                   f'the motor to subscribe {topic}')
        message = Float64(data=value)
        publisher.publish(message)
        if not once:
            timers.append(node.create_timer(1.0 / rate, lambda p=publisher, m=message:
                                            p.publish(m)))
    return timers


def test_the_readmes_topic_pub_lines_turn_the_motor_until_they_stop(rig: Rig) -> None:
    commands = readme_commands()
    assert {(topic, value) for _, topic, value in commands} == {
        ('/valve_a/command', FORWARD[0]), ('/valve_b/command', FORWARD[1])}
    timers = publish_like_topic_pub(rig, once=False)
    probe = rig.probe
    probe.wait_for_samples(0.5)
    # Well past command_timeout (0.5 s): still turning at the offline speed.
    assert probe.mean_speed(1.0) == pytest.approx(offline_speed(FORWARD), rel=0.02)
    for timer in timers:                              # Ctrl-C on both
        rig.probe.node.destroy_timer(timer)
    spin_until(rig.executor, lambda: probe.joint_states[-1].velocity[0] == 0.0, 5.0,
               'the watchdog to close the valves and the rotor to stop')


@pytest.mark.parametrize('rig', [('command_timeout:=0.0',)], indirect=True)
def test_without_the_watchdog_one_command_each_holds_and_the_node_warns(
        capfd, rig: Rig) -> None:                      # capfd first: it sees the start-up
    assert ('command_timeout = 0: the valve watchdog is off'
            in capfd.readouterr().err)                       # at start-up
    publish_like_topic_pub(rig, once=True)
    probe = rig.probe
    probe.wait_for_samples(1.5)                              # 3 default timeouts
    assert probe.mean_speed(0.5) == pytest.approx(offline_speed(FORWARD), rel=0.02)


def set_parameter(rig: Rig, name: str, value: object):
    client = AsyncParameterClient(rig.probe.node, 'air_motor')
    assert client.wait_for_services(timeout_sec=5.0)
    future = client.set_parameters([Parameter(name, value=value)])
    spin_until(rig.executor, future.done, 5.0, f'the answer to setting {name}')
    (result,) = future.result().results
    return result


def test_parameter_changes_at_run_time_are_applied_or_rejected(rig: Rig) -> None:
    expected = offline_speed(FORWARD, supply_pressure=350000.0)
    probe = rig.probe
    probe.hold(*FORWARD)
    probe.wait_for_samples(0.3)
    before = probe.mean_speed(0.2)
    rejected = {
        'vanes': (16, 'read-only'),
        'eccentricity': (0.0, "parameter 'eccentricity' = 0.0: must be a finite number > 0"),
        'rotor_radius': (0.034, "rotor_radius + eccentricity must be <= body_radius"),
        'publish_rate': (5000.0, "parameter 'publish_rate' = 5000.0: must be <= physics_rate"),
        'supply_pressure': (90000.0, 'must be > exhaust_pressure'),
        'inertia': (1e-12, ("parameter 'inertia' = 1e-12: too small for the node: "
                            'viscous_friction / inertia is 9e+10 1/s')),
    }
    for name, (value, reason) in rejected.items():
        result = set_parameter(rig, name, value)
        assert not result.successful and reason in result.reason, (name, result.reason)
    assert rig.motor.get_parameter('eccentricity').value == 0.004
    assert rig.motor.runtime.params == MotorNodeParameters.model_from_mapping(
        read_params_file(shipped_config('motor.yaml')))
    assert probe.mean_speed(0.2) == pytest.approx(before, rel=0.02)   # still running
    assert set_parameter(rig, 'supply_pressure', 350000.0).successful
    probe.wait_for_samples(0.4)
    assert probe.mean_speed(0.3) == pytest.approx(expected, rel=0.02)


@pytest.mark.parametrize('rig', [('use_sim_time:=true',)], indirect=True)
def test_with_use_sim_time_the_node_clock_follows_clock(rig: Rig) -> None:
    """The node clock is read as the system clock only while use_sim_time is false."""
    start = 5000.0
    clock = rig.probe.node.create_publisher(Clock, '/clock', 10)
    published = []

    def advance() -> None:
        published.append(start + 0.01 * len(published))
        seconds = published[-1]
        clock.publish(Clock(clock=TimeMsg(sec=int(seconds),
                                          nanosec=round(seconds % 1.0 * 1e9))))
    rig.probe.node.create_timer(0.01, advance)
    spin_until(rig.executor, lambda: rig.probe.joint_states
               and stamp_seconds(rig.probe.joint_states[-1]) > start + 0.5, 10.0,
               'joint_states stamped on /clock')
    last = stamp_seconds(rig.probe.joint_states[-1])
    assert start + 0.5 < last <= published[-1]
    assert abs(rig.probe.now() - last) > 1e6                  # far from the system clock
    # A node clock that follows /clock need not keep the wall clock's pace: every
    # period is ticked on the wall clock, as before batched ticks.
    assert not rig.motor.runtime.batches_ticks


@pytest.mark.parametrize('override, message', [
    ('vanes:=2', "parameter 'vanes' = 2: must be an integer >= 3"),
    ('inertia:=1e-12', "parameter 'inertia' = 1e-12: too small for the node"),
])
def test_invalid_parameter_at_construction_raises_parameter_error(ros_context, override: str,
                                                                  message: str) -> None:
    with pytest.raises(ParameterError, match=message):
        MotorNode(context=ros_context, cli_args=['--ros-args', '-p', override])


def test_initial_pressures_default_to_zero_for_exhaust_and_take_integers(ros_context) -> None:
    node = MotorNode(context=ros_context,
                     cli_args=['--ros-args', '-p', 'initial_pressure_b:=250000'])
    try:
        assert node.get_parameter('initial_pressure_a').value == 0.0      # set: 0 = exhaust
        assert node.describe_parameter('initial_pressure_a').type == Parameter.Type.DOUBLE.value
        assert node.get_parameter('initial_pressure_b').value == 250000.0   # int accepted
        # The state it starts from (the physics loop is already running: the state moves).
        initial = node.runtime.plant.model.initial_state()
        assert initial.p_a == 101325.0 and initial.p_b == 250000.0
        descriptor = node.describe_parameter('vanes')
        assert descriptor.read_only and descriptor.integer_range[0].from_value == 3
        assert 'Pa' in node.describe_parameter('supply_pressure').description
    finally:
        node.destroy_node()


def test_ros2_run_finds_the_executable() -> None:
    executable = installed_executable('motor_node')
    assert executable.is_file() and os.access(executable, os.X_OK)
    assert shipped_config('motor.yaml').is_file()


@pytest.mark.parametrize('rig', [('volume_model:=cells', 'vanes:=8')], indirect=True)
def test_the_cell_model_publishes_every_cells_pressure(rig: Rig) -> None:
    from std_msgs.msg import Float64MultiArray

    from airmotor_sim.interfaces import CELL_PRESSURES

    cells: list[Float64MultiArray] = []
    rig.probe.node.create_subscription(Float64MultiArray, CELL_PRESSURES, cells.append, QOS)
    expected = offline_speed(FORWARD, volume_model='cells', vanes=8)
    probe = rig.probe
    probe.hold(*FORWARD)
    probe.wait_for_samples(0.4)
    speed = probe.mean_speed(0.4)
    spin_until(rig.executor, lambda: len(cells) > 10, 10.0, 'cell pressures')
    message = cells[-1]
    assert [(d.label, d.size) for d in message.layout.dim] == [('cell', 8)]
    pressures = np.array(message.data)
    assert len(pressures) == 8
    # Running forward: some cells are at the supply side's pressure, some at the exhaust's.
    assert pressures.max() > 4.5e5 and pressures.min() < 3.5e5
    assert speed == pytest.approx(expected, rel=0.02)


def test_the_lumped_model_has_no_cell_pressures_topic(rig: Rig) -> None:
    from airmotor_sim.interfaces import CELL_PRESSURES

    rig.probe.wait_for_samples(0.1)
    topics = {name for name, _ in rig.probe.node.get_topic_names_and_types()}
    assert '/joint_states' in topics and '/' + CELL_PRESSURES not in topics
