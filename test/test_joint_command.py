"""Joint commands of ros2_control's JointStateTopicSystem: reading, the plugin's
threshold logic, the follower's modes, holding and watchdog (no ROS)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest

from airmotor_sim.control.joint_command import (
    POSITION,
    VELOCITY,
    JointCommandFollower,
    JointValues,
    command_difference,
    joint_entry,
    plugin_publishes,
)
from airmotor_sim.control.position_loop import position_speed_setpoint
from airmotor_sim.control.speed_loop import ControllerConfig

NAN = math.nan
CONFIG = ControllerConfig()


def _message(name, position=(), velocity=(), effort=()):
    return SimpleNamespace(name=list(name), position=list(position), velocity=list(velocity),
                           effort=list(effort))


def test_joint_entry_reads_the_joint_by_name_and_only_the_filled_arrays() -> None:
    message = _message(['other', 'rotor_joint'], velocity=[9.0, 3.5])
    assert joint_entry(message, 'rotor_joint') == JointValues(None, 3.5, None)
    assert joint_entry(message, 'wheel') is None
    both = joint_entry(_message(['rotor_joint'], [1.0], [NAN]), 'rotor_joint')
    assert both.position == 1.0 and math.isnan(both.velocity) and both.effort is None


def test_command_difference_is_the_plugins_sum_over_declared_interfaces() -> None:
    state = JointValues(1.0, 2.0, 0.3)
    assert command_difference(JointValues(velocity=2.5), state) == 0.5
    assert command_difference(JointValues(1.5, 2.5), state) == 1.0
    # An unset command interface (NaN) or a state not read yet makes the sum NaN.
    assert math.isnan(command_difference(JointValues(NAN, 2.0), state))
    assert math.isnan(command_difference(JointValues(velocity=2.0), JointValues()))


@pytest.mark.parametrize('difference, threshold, publishes', [
    (0.0, 1e-5, False), (1e-5, 1e-5, False), (2e-5, 1e-5, True),
    (0.0, -1.0, True), (NAN, 1e-5, True), (NAN, 1e9, True),
])
def test_plugin_publishes_unless_the_difference_is_at_most_the_threshold(
        difference: float, threshold: float, publishes: bool) -> None:
    assert plugin_publishes(difference, threshold) is publishes


def test_velocity_command_is_the_speed_setpoint_and_holds_while_the_joint_is_on_it() -> None:
    follower = JointCommandFollower(CONFIG)
    assert follower.speed_setpoint(0.0) is None
    follower.receive(JointValues(velocity=0.0), 0.0)
    assert follower.mode == VELOCITY
    # At rest on the command (stiction: omega exactly 0) the plugin is silent: the
    # command holds far beyond joint_command_timeout.
    for k in range(1, 200):
        follower.measure(JointValues(1.0, 0.0, 0.0), 0.01 * k)
        assert follower.speed_setpoint(0.01 * k) == 0.0
    assert not follower.lost
    assert follower.drain_events() == [('info', "joint_commands: following the velocity "
                                                "command of 'rotor_joint'")]


def test_silence_while_the_joint_is_off_its_command_stops_the_motor_until_the_next() -> None:
    follower = JointCommandFollower(CONFIG)
    follower.receive(JointValues(velocity=30.0), 0.0)
    follower.drain_events()
    t = 0.0
    while not follower.lost:
        t += 0.01
        follower.measure(JointValues(t, 29.5, 0.1), t)   # 0.5 rad/s off: the plugin would send
        setpoint = follower.speed_setpoint(t)
        assert setpoint == (0.0 if follower.lost else 30.0)
    assert t == pytest.approx(CONFIG.joint_command_timeout + 0.01, abs=0.011)
    (level, text), = follower.drain_events()
    assert level == 'warn' and 'lost' in text and 'stopping the motor' in text
    assert follower.speed_setpoint(t + 1.0) == 0.0
    follower.receive(JointValues(velocity=-5.0), t + 1.0)
    assert not follower.lost and follower.speed_setpoint(t + 1.0) == -5.0
    assert follower.drain_events()[0][1].endswith('back: following the velocity command')


def test_on_command_resets_the_watchdog_and_a_zero_timeout_disables_it() -> None:
    follower = JointCommandFollower(CONFIG)
    follower.receive(JointValues(velocity=10.0), 0.0)
    follower.measure(JointValues(0.0, 10.0, 0.0), 0.15)      # on the command at 0.15 s
    follower.measure(JointValues(0.0, 9.0, 0.0), 0.3)
    assert follower.speed_setpoint(0.45) == 10.0           # off since 0.3 s only
    assert follower.speed_setpoint(0.51) == 0.0 and follower.lost
    disabled = JointCommandFollower(CONFIG.replace(joint_command_timeout=0.0))
    disabled.receive(JointValues(velocity=10.0), 0.0)
    disabled.measure(JointValues(0.0, 9.0, 0.0), 100.0)
    assert disabled.speed_setpoint(100.0) == 10.0


def test_an_unset_interface_makes_every_silence_a_loss() -> None:
    # Velocity claimed, position declared but unclaimed (NaN): the plugin publishes in
    # every cycle, so even a joint exactly on the velocity is expected to hear from it.
    follower = JointCommandFollower(CONFIG)
    follower.receive(JointValues(NAN, 0.0), 0.0)
    assert follower.mode == VELOCITY
    follower.measure(JointValues(0.0, 0.0, 0.0), 0.01)
    assert follower.speed_setpoint(0.2) == 0.0 and not follower.lost
    assert follower.speed_setpoint(0.22) == 0.0 and follower.lost


def test_threshold_minus_one_expects_a_command_in_every_cycle() -> None:
    follower = JointCommandFollower(CONFIG.replace(trigger_joint_command_threshold=-1.0))
    follower.receive(JointValues(velocity=0.0), 0.0)
    follower.measure(JointValues(0.0, 0.0, 0.0), 0.01)
    assert follower.speed_setpoint(0.22) == 0.0 and follower.lost


def test_without_states_the_watchdog_concludes_nothing() -> None:
    # Last seen on the command, then the states stop (the feedback watchdog's case):
    # the silent plugin is not taken for a dead one.
    follower = JointCommandFollower(CONFIG)
    follower.receive(JointValues(velocity=0.0), 0.0)
    follower.measure(JointValues(0.0, 0.0, 0.0), 0.01)
    assert follower.speed_setpoint(5.0) == 0.0 and not follower.lost


def test_position_command_goes_through_the_position_loop() -> None:
    follower = JointCommandFollower(CONFIG)
    follower.receive(JointValues(position=2.0), 0.0)
    assert follower.mode == POSITION
    assert follower.speed_setpoint(0.0) == 0.0                 # no position measured yet
    follower.measure(JointValues(1.0, 0.0, 0.0), 0.01)
    assert follower.speed_setpoint(0.01) == position_speed_setpoint(2.0, 1.0, CONFIG) == 5.0
    follower.measure(JointValues(-10.0, 0.0, 0.0), 0.02)
    assert follower.speed_setpoint(0.02) == CONFIG.max_position_speed
    follower.measure(JointValues(1.995, 0.0, 0.0), 0.03)
    assert follower.speed_setpoint(0.03) == 0.0                # within the tolerance


def test_with_both_entries_finite_the_one_that_changed_decides() -> None:
    follower = JointCommandFollower(CONFIG)
    # A position controller active, the velocity interface never claimed.
    follower.receive(JointValues(1.0, NAN), 0.0)
    assert follower.mode == POSITION
    # Then a velocity controller: the position keeps its last value (1.0).
    follower.receive(JointValues(1.0, 4.0), 0.01)
    assert follower.mode == VELOCITY and follower.speed_setpoint(0.01) == 4.0
    follower.receive(JointValues(1.0, 4.0), 0.02)                 # neither changed
    assert follower.mode == VELOCITY
    # Back to a position controller: the velocity keeps its last value (4.0).
    follower.receive(JointValues(3.0, 4.0), 0.03)
    assert follower.mode == POSITION
    # A trajectory controller with both interfaces: both change, position wins.
    follower.receive(JointValues(3.1, 2.0), 0.04)
    assert follower.mode == POSITION
    # A first message with both finite: position.
    fresh = JointCommandFollower(CONFIG)
    fresh.receive(JointValues(0.5, 1.0), 0.0)
    assert fresh.mode == POSITION


def test_a_message_without_a_usable_entry_keeps_the_command_and_feeds_the_watchdog() -> None:
    follower = JointCommandFollower(CONFIG)
    follower.receive(JointValues(velocity=7.0), 0.0)
    follower.receive(JointValues(NAN, NAN), 0.15)
    follower.measure(JointValues(0.0, 1.0, 0.0), 0.3)
    assert follower.speed_setpoint(0.3) == 7.0 and follower.mode == VELOCITY
    follower.receive(JointValues(effort=0.4), 0.31)              # effort only: no command
    assert follower.speed_setpoint(0.32) == 7.0


def test_release_hands_the_setpoint_back() -> None:
    follower = JointCommandFollower(CONFIG)
    follower.receive(JointValues(velocity=7.0), 0.0)
    follower.release()
    assert follower.mode is None and follower.speed_setpoint(10.0) is None


def test_a_late_sample_does_not_conclude_that_commands_are_lost() -> None:
    # The controller itself was stalled: a command may wait in its queue behind the
    # late timer call, so only the next punctual sample may conclude.
    follower = JointCommandFollower(CONFIG)
    follower.receive(JointValues(velocity=10.0), 0.0)
    follower.measure(JointValues(0.0, 9.0, 0.0), 0.005)
    assert follower.speed_setpoint(0.5, punctual=False) == 10.0 and not follower.lost
    follower.receive(JointValues(velocity=10.0), 0.501)          # it was in the queue
    assert follower.speed_setpoint(0.505) == 10.0 and not follower.lost
