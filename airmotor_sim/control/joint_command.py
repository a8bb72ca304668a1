"""Joint commands of ros2_control's topic-based hardware interface (no ROS).

ros2_control drives the motor through ``joint_state_topic_hardware_interface/
JointStateTopicSystem`` (ros-controls/topic_based_hardware_interfaces). In every cycle
of the controller_manager its ``write()``:

- sums, over the joints and their declared command interfaces (position, velocity,
  effort), |state - command|, the state being the latest it read from its
  ``joint_states_topic``;
- publishes a sensor_msgs/JointState on its ``joint_commands_topic`` unless that sum is
  ``<= trigger_joint_command_threshold``: ``name`` the joints, and only the arrays of
  the declared command interfaces filled, with the command values.

ros2_control starts every command interface at NaN, and a command interface no
controller claims stays NaN; |state - NaN| is NaN, and NaN <= threshold is false, so
a plugin with an unclaimed command interface publishes in every cycle. The threshold
only silences it when every declared command is finite and the joint sits on it.
:func:`command_difference` and :func:`plugin_publishes` are that logic, used by the
controller (below) and by the tests' stand-in for the plugin.

How ``speed_controller`` reads a command for its joint (:func:`joint_entry`,
:class:`JointCommandFollower`):

- entries that are NaN, or missing (array shorter than ``name``), carry no command;
- a finite ``velocity`` is a speed setpoint; a finite ``position`` a position setpoint,
  through the position loop (:mod:`airmotor_sim.control.position_loop`); a finite
  ``effort`` is refused (:data:`EFFORT_REFUSED`);
- with both position and velocity finite (both declared, and both claimed once: a
  joint_trajectory_controller with both interfaces, or a velocity controller after a
  position controller, which leaves its last value behind), the entry whose value
  changed since the previous command decides; when both changed, position (the
  velocity of a trajectory is its derivative); when neither did, the mode stays;
- a command holds until replaced: the plugin falls silent while the joint is on its
  command. Silence is only trusted while it is expected: a command counts as lost
  when the joint's states have shown it off the command (the plugin's sum above
  ``trigger_joint_command_threshold``) for ``joint_command_timeout`` without a command
  arriving, since a live plugin sends one in its next cycle. The controller then stops
  the motor (speed setpoint 0) until the next command. Without states nothing is
  concluded (the feedback watchdog closes the valves then). A dead controller_manager
  is so caught, except when it dies with the joint on its command: the motor then
  simply stays there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Protocol, Sequence

from airmotor_sim.control.position_loop import position_speed_setpoint
from airmotor_sim.control.speed_loop import ControllerConfig

POSITION = 'position'
VELOCITY = 'velocity'

#: Why an effort command is refused (logged, throttled).
EFFORT_REFUSED = ('effort commands are refused: the air motor\'s torque is set by its '
                  'chamber pressures, and there is no pressure loop to follow a torque; '
                  'command velocity or position')


@dataclass(frozen=True)
class JointValues:
    """One joint's entries of a sensor_msgs/JointState (a command or a state).

    Attributes
    ----------
    position, velocity, effort : float or None
        The entry in rad, rad/s, N m; None where the message has no such entry. NaN
        stays NaN (an unset ros2_control interface).
    """

    position: float | None = None
    velocity: float | None = None
    effort: float | None = None


class JointStateLike(Protocol):
    """What :func:`joint_entry` reads: the arrays of a sensor_msgs/JointState."""

    name: Sequence[str]
    position: Sequence[float]
    velocity: Sequence[float]
    effort: Sequence[float]


def joint_entry(message: JointStateLike, joint: str) -> JointValues | None:
    """Return the entries of ``joint`` in a JointState, None if it is not named.

    Parameters
    ----------
    message : JointStateLike
        A sensor_msgs/JointState (or anything with its four arrays).
    joint : str
        The joint's name.

    Returns
    -------
    JointValues or None
        The joint's position, velocity and effort, each None where its array is
        shorter than the joint's index in ``name`` (the JointState rule: an array is
        empty or as long as ``name``).
    """
    try:
        index = list(message.name).index(joint)
    except ValueError:
        return None

    def entry(values: Sequence[float]) -> float | None:
        return float(values[index]) if index < len(values) else None
    return JointValues(entry(message.position), entry(message.velocity), entry(message.effort))


def command_difference(command: JointValues, state: JointValues) -> float:
    """Return the plugin's sum of |state - command| over the command's interfaces.

    Parameters
    ----------
    command : JointValues
        The command; its entries that are not None are the declared interfaces.
    state : JointValues
        The joint's latest state; a missing entry counts as NaN (ros2_control's
        initial value).

    Returns
    -------
    float
        The sum, NaN when a term is (an unset command or state).
    """
    total = 0.0
    for interface in fields(JointValues):
        commanded = getattr(command, interface.name)
        if commanded is None:
            continue
        measured = getattr(state, interface.name)
        total += abs((math.nan if measured is None else measured) - commanded)
    return total


def plugin_publishes(difference: float, threshold: float) -> bool:
    """Return whether JointStateTopicSystem publishes a command at this difference.

    Parameters
    ----------
    difference : float
        :func:`command_difference` summed over the plugin's joints.
    threshold : float
        Its ``trigger_joint_command_threshold`` (-1: always publish).

    Returns
    -------
    bool
        ``not difference <= threshold``: a NaN difference always publishes.
    """
    return not difference <= threshold


def _finite(value: float | None) -> bool:
    return value is not None and math.isfinite(value)


def _changed(new: float | None, old: float | None) -> bool:
    return _finite(new) and not (_finite(old) and new == old)


class JointCommandFollower:
    """Turns joint commands into the speed loop's setpoint, with the command watchdog.

    Call :meth:`receive` with every command for the joint, :meth:`measure` with every
    state of it, and :meth:`speed_setpoint` once per control sample; all times on one
    clock, in s. See the module docstring for the rules.

    Parameters
    ----------
    config : ControllerConfig
        ``joint_name``, the position loop's settings, ``joint_command_timeout`` and
        ``trigger_joint_command_threshold``.
    """

    def __init__(self, config: ControllerConfig = ControllerConfig()) -> None:
        self._config = config
        self._mode: str | None = None
        self._target = 0.0              # the followed command: rad/s or rad
        self._command: JointValues | None = None
        self._state: JointValues | None = None
        # Time from which the joint has been off the command with no command since
        # (None: on it, or not known to be off).
        self._off_since: float | None = None
        self._lost = False
        self._events: list[tuple[str, str]] = []

    @property
    def mode(self) -> str | None:
        """:data:`POSITION`, :data:`VELOCITY`, or None when no joint command is followed."""
        return self._mode

    @property
    def lost(self) -> bool:
        """True from the watchdog's stop until the next command."""
        return self._lost

    def configure(self, config: ControllerConfig) -> None:
        """Apply new settings; the held command stays."""
        self._config = config

    def release(self) -> None:
        """Drop the joint command: another setpoint source (``speed_setpoint``) took over."""
        self._mode = None
        self._command = None
        self._lost = False

    def receive(self, command: JointValues, t: float) -> None:
        """Take a joint command that arrived at ``t``.

        Parameters
        ----------
        command : JointValues
            The joint's entries of the message (:func:`joint_entry`).
        t : float
            Time of arrival, s.
        """
        self._off_since = None
        position, velocity = command.position, command.velocity
        if _finite(position) and _finite(velocity):
            previous = self._command or JointValues()
            position_changed = _changed(position, previous.position)
            if _changed(velocity, previous.velocity) and not position_changed:
                mode = VELOCITY
            elif position_changed:
                mode = POSITION
            else:
                mode = self._mode or POSITION
        elif _finite(position):
            mode = POSITION
        elif _finite(velocity):
            mode = VELOCITY
        else:
            mode = None
        self._command = command
        if mode is None:
            return
        joint = self._config.joint_name
        if self._lost:
            self._lost = False
            self._events.append(('info', f'joint_commands for {joint!r} back: following the '
                                         f'{mode} command'))
        elif mode != self._mode:
            self._events.append(('info', f'joint_commands: following the {mode} command of '
                                         f'{joint!r}'))
        self._mode = mode
        self._target = position if mode == POSITION else velocity
        self._observe(t)

    def measure(self, state: JointValues, t: float) -> None:
        """Take the joint's latest state (from joint_states) at ``t``."""
        self._state = state
        self._observe(t)

    def _observe(self, t: float) -> None:
        if self._command is None or self._state is None:
            return
        difference = command_difference(self._command, self._state)
        if not plugin_publishes(difference, self._config.trigger_joint_command_threshold):
            self._off_since = None
        elif self._off_since is None:
            self._off_since = t

    def speed_setpoint(self, t: float, punctual: bool = True) -> float | None:
        """Return the speed setpoint for the control sample at ``t``.

        Parameters
        ----------
        t : float
            Time of the sample, s.
        punctual : bool
            False when this sample comes late (the controller itself did not run for a
            while): the watchdog then does not conclude, since commands that came
            meanwhile may still wait in the controller's queue behind this sample.

        Returns
        -------
        float or None
            rad/s: the velocity command, the position loop's output (0 without a
            position measurement), or 0 after the watchdog stopped the motor; None
            when no joint command is followed (the setpoint is someone else's).
        """
        if self._lost:
            return 0.0
        if self._mode is None:
            return None
        config = self._config
        timeout = config.joint_command_timeout
        if (punctual and timeout > 0.0 and self._off_since is not None
                and t - self._off_since > timeout):
            self._lost = True
            self._events.append((
                'warn', f'joint_commands for {config.joint_name!r} lost: none for '
                        f'{timeout:g} s (joint_command_timeout) while the joint was off the '
                        f'{self._mode} command by more than '
                        f'{config.trigger_joint_command_threshold:g} (trigger_joint_command_'
                        'threshold): stopping the motor until the next command'))
            return 0.0
        if self._mode == VELOCITY:
            return self._target
        position = None if self._state is None else self._state.position
        if not _finite(position):
            return 0.0
        return position_speed_setpoint(self._target, position, config)

    def drain_events(self) -> list[tuple[str, str]]:
        """Return and forget what happened since the last call: (level, text) pairs."""
        events, self._events = self._events, []
        return events
