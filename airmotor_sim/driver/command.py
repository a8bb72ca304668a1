"""The command stage of the driver: from the inputs that arrive to the valve command the
plant integrates with.

An input that arrives is checked (a non-finite value is ignored, the last valid value
stays; a spool displacement beyond ``max_spool_displacement`` is clamped; both warn at
most once per :data:`~airmotor_sim.driver.events.LOG_THROTTLE_INTERVAL` per input),
then a valve command waits out the dead time (``command_delay``,
:class:`CommandDeadTime`) before it acts. The watchdog closes both valves when no valve
command came for ``command_timeout`` (on the node clock; 0 turns it off, with a warning
at start-up and whenever it is set to 0), until the next command. A stuck valve
(:mod:`airmotor_sim.driver.faults`) holds its opening over all of that, the watchdog's
closing included.

Lockstep (``lockstep``): every published state must be answered by a command on each
valve topic before the node runs the next tick (:attr:`CommandStage.awaiting_answer`).
The node does the waiting; this stage keeps the account: a timeout
(:meth:`CommandStage.lockstep_timed_out`) makes the loop carry on with the last
command, without waiting, until a valve command arrives again.

The command is built once per change (:attr:`CommandStage.command`), not per tick: the
tick asks for it every time.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from collections.abc import Hashable
from dataclasses import dataclass
from typing import Mapping

from airmotor_sim.driver.events import EventLog, LogEvent
from airmotor_sim.driver.node_config import NodeConfig
from airmotor_sim.interfaces import LOAD_TORQUE, VALVE_A_COMMAND, VALVE_B_COMMAND
from airmotor_sim.physics.model import ValveCommand
from airmotor_sim.physics.params import MotorParams

_NS = 1_000_000_000


class Input(enum.Enum):
    """The inputs of the motor, valued by their default (relative) topic names."""

    VALVE_A = VALVE_A_COMMAND
    VALVE_B = VALVE_B_COMMAND
    LOAD_TORQUE = LOAD_TORQUE


#: Logged at start-up and when ``command_timeout`` is set to 0.
WATCHDOG_OFF = LogEvent(
    'warn', 'command_timeout = 0: the valve watchdog is off, the valves keep the last '
            'command however old it is (for manual experiments; a controller should '
            'publish at a steady rate with the watchdog on)')


@dataclass(frozen=True)
class CommandSettings:
    """What the command stage reads of the node's settings and the motor's parameters.

    Attributes
    ----------
    command_timeout : float
        Watchdog timeout in s (0: off).
    command_delay : float
        Dead time of the valve commands in s.
    lockstep : bool
        Whether each publication waits for an answer on both valve topics.
    max_spool_displacement : float
        The valves' stroke in m: commands beyond it are clamped.
    """

    command_timeout: float
    command_delay: float
    lockstep: bool
    max_spool_displacement: float

    @classmethod
    def of(cls, config: NodeConfig, params: MotorParams) -> CommandSettings:
        """Return the command settings of the node settings and the parameters."""
        return cls(config.command_timeout, config.command_delay, config.lockstep,
                   params.max_spool_displacement)


class CommandDeadTime:
    """Valve commands held for ``command_delay`` before they act.

    Parameters
    ----------
    delay : float
        Dead time in s (0: :meth:`push` is not to be used, commands act at once).
    """

    def __init__(self, delay: float) -> None:
        self.delay_ns = round(delay * _NS)
        self._queue: deque[tuple[int, Hashable, float]] = deque()

    def push(self, which: Hashable, value: float, arrival_ns: int) -> None:
        """Queue a command that arrived at ``arrival_ns``."""
        self._queue.append((arrival_ns + self.delay_ns, which, value))

    def due(self, start_ns: int) -> list[tuple[Hashable, float]]:
        """Return, oldest first, the commands that act over a tick starting at ``start_ns``.

        A command acts over every tick whose interval starts at or after arrival +
        delay, so that with delay 0 it would act from the tick after its arrival, as an
        undelayed one does.
        """
        released = []
        while self._queue and self._queue[0][0] <= start_ns:
            _, which, value = self._queue.popleft()
            released.append((which, value))
        return released

    def shift(self, jump_ns: int) -> None:
        """Move the queued commands' times by a jump of the clock."""
        self._queue = deque((due + jump_ns, which, value) for due, which, value in self._queue)

    def clear(self) -> None:
        """Drop every queued command (the valves closed, or a reset)."""
        self._queue.clear()


class CommandStage:
    """Inputs in, the valve command the plant sees out.

    Parameters
    ----------
    settings : CommandSettings
        The stage's settings.
    topics : Mapping[Input, str]
        Names of the inputs to use in messages.
    log : EventLog
        Where the stage's events go.
    """

    def __init__(self, settings: CommandSettings, topics: Mapping[Input, str],
                 log: EventLog) -> None:
        self.settings = settings
        self._topics = topics
        self._log = log
        self._values = {i: 0.0 for i in Input}
        # The values as a ValveCommand, built when first asked for after a change: every
        # assignment to _values or _held resets it.
        self._command: ValveCommand | None = None
        self._held: dict[Input, float] = {}          # stuck valves: the opening they hold
        self._last_valve_ns: int | None = None
        self._watchdog_tripped = False
        self._dead_time = CommandDeadTime(settings.command_delay)
        # Lockstep: valve inputs that have not answered the last published state yet,
        # and whether the loop carries on without waiting after a timeout.
        self._unanswered: set[Input] = set()
        self._running_free = False
        if settings.command_timeout <= 0.0:
            log.add_event(WATCHDOG_OFF)

    def configure(self, settings: CommandSettings) -> None:
        """Take new settings (a parameter change between ticks; the dead time is
        read-only)."""
        if settings.command_timeout <= 0.0 < self.settings.command_timeout:
            self._log.add_event(WATCHDOG_OFF)
        self.settings = settings

    @property
    def command(self) -> ValveCommand:
        """The inputs the model integrates with now (watchdog, clamping, dead time and
        stuck valves applied)."""
        if self._command is None:                 # built once per change, not per tick
            values = {**self._values, **self._held} if self._held else self._values
            self._command = ValveCommand(values[Input.VALVE_A], values[Input.VALVE_B],
                                         values[Input.LOAD_TORQUE])
        return self._command

    @property
    def needs_every_period(self) -> bool:
        """True when the stage must see every physics period (dead time, lockstep)."""
        return self.settings.lockstep or self._dead_time.delay_ns > 0

    def receive(self, which: Input, value: float, now_ns: int) -> None:
        """Take a new input value; it acts from the next tick on (after the dead time).

        Parameters
        ----------
        which : Input
            Which input.
        value : float
            Spool displacement in m (valves) or torque in N m (load).
        now_ns : int
            Node-clock time of arrival in ns.
        """
        topic = self._topics[which]
        if which is not Input.LOAD_TORQUE:
            self._answer(which)
        if not math.isfinite(value):
            self._log.throttled('warn', (which, 'non-finite'), now_ns,
                                f'ignored non-finite value {value!r} on {topic} '
                                f'(keeping {self._values[which]!r})')
            return
        if which is not Input.LOAD_TORQUE:
            limit = self.settings.max_spool_displacement
            if abs(value) > limit:
                clamped = math.copysign(limit, value)
                self._log.throttled('warn', (which, 'clamped'), now_ns,
                                    f'clamped {value!r} m on {topic} to {clamped!r} m '
                                    f'(max_spool_displacement)')
                value = clamped
            self._last_valve_ns = now_ns
            if self._watchdog_tripped:
                self._watchdog_tripped = False
                self._log.add('info', f'valve commands resumed ({topic})')
            if self._dead_time.delay_ns > 0:
                self._dead_time.push(which, value, now_ns)
                return
        self._values[which] = value
        self._command = None

    def release_due(self, start_ns: int) -> None:
        """Let the delayed commands act that are due over a tick starting at ``start_ns``."""
        for which, value in self._dead_time.due(start_ns):
            self._values[which] = value
            self._command = None

    # The watchdog ----------------------------------------------------------------------

    def watchdog_deadline_ns(self) -> int | None:
        """Return the clock time after which the watchdog trips (None: it cannot)."""
        timeout = self.settings.command_timeout
        if timeout <= 0.0 or self._watchdog_tripped or self._last_valve_ns is None:
            return None
        return self._last_valve_ns + round(timeout * _NS)

    def run_watchdog(self, now_ns: int) -> None:
        """Close both valves if the watchdog's deadline passed by ``now_ns``."""
        deadline = self.watchdog_deadline_ns()
        if deadline is None or now_ns <= deadline:
            return
        self._watchdog_tripped = True
        self._values[Input.VALVE_A] = self._values[Input.VALVE_B] = 0.0
        self._command = None
        self._dead_time.clear()
        self._log.add('warn', f'no valve command for {self.settings.command_timeout:g} s '
                              '(command_timeout): both valves closed until the next command')

    @property
    def watchdog_tripped(self) -> bool:
        """True while the watchdog keeps the valves closed."""
        return self._watchdog_tripped

    def watchdog_status(self) -> str:
        """Return the watchdog's state for the diagnostics."""
        if self.settings.command_timeout <= 0.0:
            return 'disabled'
        if self._watchdog_tripped:
            return 'tripped: valves closed'
        if self._last_valve_ns is None:
            return 'armed, no command yet'
        return 'ok'

    def command_age(self, now_ns: int) -> str:
        """Return the time since the last valve command in s for the diagnostics."""
        if self._last_valve_ns is None:
            return 'never'
        return f'{(now_ns - self._last_valve_ns) / _NS:.3f}'

    # Closing, holding and stuck valves ----------------------------------------------

    def close_valves(self) -> None:
        """Close both valves and forget the last command (a reset or a recovery; the
        load torque stays: it is the environment's)."""
        self._values[Input.VALVE_A] = self._values[Input.VALVE_B] = 0.0
        self._command = None
        self._last_valve_ns = None
        self._watchdog_tripped = False
        self._dead_time.clear()

    def hold(self) -> None:
        """Close both valves, and let lockstep forget the last publication too."""
        self.close_valves()
        self._unanswered.clear()
        self._running_free = False

    def stick(self, which: Input, opening: float | None) -> None:
        """Hold valve ``which`` at ``opening`` in m whatever is commanded (None: free it)."""
        if opening is None:
            del self._held[which]
        else:
            self._held[which] = opening
        self._command = None

    def shift(self, jump_ns: int) -> None:
        """Move the times the stage keeps by a jump of the node clock."""
        self._dead_time.shift(jump_ns)
        if self._last_valve_ns is not None:
            self._last_valve_ns += jump_ns

    # Lockstep -------------------------------------------------------------------------

    def _answer(self, which: Input) -> None:
        self._unanswered.discard(which)
        if self._running_free:
            self._running_free = False
            self._log.add('info', f'lockstep resumed: {self._topics[which]} answered')

    def published(self) -> None:
        """Lockstep: a state was published; both valve topics are to answer it."""
        if self.settings.lockstep and not self._running_free:
            self._unanswered = {Input.VALVE_A, Input.VALVE_B}

    @property
    def awaiting_answer(self) -> bool:
        """Lockstep: True while a valve topic has not answered the last published state.

        A valve command counts as the answer whatever its value (a non-finite one is
        then ignored as usual); the load torque is not part of the answer.
        """
        return bool(self._unanswered)

    def lockstep_timed_out(self, waited: float, t: float) -> None:
        """Lockstep: the answer did not come; carry on with the last command, unpaced.

        Parameters
        ----------
        waited : float
            Wall time waited, in s (for the message).
        t : float
            Model time of the state that was not answered, s (for the message).
        """
        missing = ', '.join(self._topics[i] for i in Input if i in self._unanswered)
        self._unanswered.clear()
        self._running_free = True
        command = self.command
        self._log.add(
            'warn', f'lockstep: no command on {missing} within {waited:g} s (lockstep_timeout) '
                    f'answering the state at t = {t:.6f} s; carrying on with the '
                    f'last command (valve_a = {command.valve_a:g} m, valve_b = '
                    f'{command.valve_b:g} m) until the controller answers')

    def lockstep_status(self) -> str:
        """Return lockstep's state for the diagnostics."""
        if not self.settings.lockstep:
            return 'off'
        if self._running_free:
            return 'running free: no answer within lockstep_timeout'
        return 'on'
