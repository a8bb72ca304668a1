"""The simulated motor as a real-time driver, without ROS.

:class:`MotorRuntime` is everything ``motor_node`` does except talking to ROS: it holds
the model, the integrator and the state, takes the latest inputs with their arrival
times, advances the state to the time of each tick of the physics loop, runs the
command watchdog, counts late ticks, accumulates air consumption, applies parameter
changes between ticks and recovers from a non-finite state. The node only converts
messages, parameters and clock readings into calls on it, so all of this is tested
without DDS.

Times of the node clock are integer nanoseconds (as ``rclpy.time.Time.nanoseconds``);
model time (``state.t``) is float seconds of integrated time since start.

How a tick keeps time: the state is advanced by the node-clock time elapsed since the
previous tick, in RK4 steps of at most ``max_step``
(:meth:`~airmotor_sim.physics.integrators.FixedStepIntegrator.advance` splits it). A late tick
therefore integrates a longer interval and simulated time stays locked to the clock; it
is counted as late when its interval exceeds :data:`LATE_FACTOR` nominal periods. Only
an interval longer than :data:`MAX_CATCH_UP` (the process was suspended, or the
machine is overloaded) is cut to that bound; the rest is counted as dropped time, by
which simulated time then lags the clock.

A clock that jumps is not a late tick: when the node clock goes back, or goes forward by
more than :data:`MAX_CATCH_UP` beyond the wall (monotonic) time elapsed since the last
tick (an external ``/clock`` that starts at 5000 s, ``use_sim_time`` switched, the
system clock set), the runtime restarts its timing at the new time: one warning, the
jump is neither integrated nor counted as late or dropped, and the times it keeps (last
valve command, warning throttles, the diagnostics window) move with the clock.
:meth:`MotorRuntime.restart_timing` does the same for a jump the node is told of
(rclpy's jump callbacks, with the cause). A stall moves both clocks alike and stays
dropped time.

Batched ticks (:attr:`MotorRuntime.batches_ticks`; ``batch_ticks``, the default): when
nothing needs the state of every physics period, the node's loop ticks once per
publication (and at least every :data:`MAX_BATCH`), each tick integrating the periods
since the last in one call, instead of once per period: at 1 kHz the wake-ups and the
per-tick Python cost most of the node's CPU. Anything that changes what is integrated
(an input, a reset, a fault, a parameter change) first has the periods due by its
arrival run (:meth:`MotorRuntime.catch_up`: the state is advanced to the last point of
the physics grid, whole periods from the last tick, before the arrival), so it acts
from the period it arrived in, as in a loop that ticks every period; the watchdog closes the
valves from the period its deadline falls in. What is published is therefore the same
as with a tick per period, to the integrator's tolerance (its steps fall differently).
A tick per period is kept with ``batch_ticks`` false, and where the state of every
period is used or the period's own clock is published: the
simulated clock, lockstep, a sensor model that observes every period (pressure sensor
bandwidth, sensor delay), the command dead time, an injected ``supply_loss`` (its
pressure falls tick by tick) and a node clock that follows an external ``/clock``
(:attr:`MotorRuntime.external_clock`). Late ticks are counted against each tick's own
nominal interval: a tick is late when it comes more than ``LATE_FACTOR - 1`` physics
periods after it was due.

Escaping a busy moment (batched ticks only): where several nodes, or a node and the
subscribers it wakes, share few cores, whether a tick comes on time depends on its
phase: a node whose ticks fall where another process is busy (another node's tick, a
subscriber taking its publication, a controller's burst of commands) is late on most
of them, one a few milliseconds away on almost none. When more than
:data:`ESCAPE_LATE_FRACTION` of the :data:`ESCAPE_WINDOW` ticks since the last check were
late, the loop moves its publication times later by a random whole number of physics
periods within a publish period (the next interval between publications is that much
longer; the rate stays), at most once per :data:`ESCAPE_WINDOW` ticks. Diagnostics
count the moves (``publication times moved``); each is logged. With a tick per period
the publication times stay on the physics grid and nothing moves.

On the simulated clock (``publish_clock``, :meth:`MotorRuntime.tick_simulated`) the
runtime is its own clock: each tick advances it, and the state, by exactly one physics
period, so simulated time never drops and nothing is late in simulated time; how fast
it runs against the wall clock is the achieved real-time factor of the diagnostics.

Lockstep (``lockstep``): every published state must be answered by a command on each
valve topic before the node runs the next tick (:attr:`MotorRuntime.awaiting_answer`).
The node does the waiting; the runtime keeps the account: a timeout
(:meth:`MotorRuntime.lockstep_timed_out`) makes it carry on with the last command,
without waiting, until a valve command arrives again.

Sensors and faults: each publication goes through the sensor models
(:class:`~airmotor_sim.driver.sensors.SensorChain`; with every model off the
measurement is the true state itself) and then the injected faults
(:mod:`airmotor_sim.driver.faults`); valve commands through the dead time
(:class:`~airmotor_sim.driver.sensors.CommandDeadTime`) and the stuck valves; the
physics through the faults that change the plant (supply loss, leak).
"""

from __future__ import annotations

import enum
import math
import random
import time
from dataclasses import dataclass, fields, replace
from typing import Callable, Mapping

from airmotor_sim.config_schema import ParameterError
from airmotor_sim.driver.diagnostics import (
    Diagnostics,
    LoopStats,
    ReportInputs,
    ReportMark,
    report,
)
from airmotor_sim.driver.faults import (
    DESCRIPTIONS,
    FEEDBACK_LOSS,
    LEAK,
    SENSOR_FREEZE,
    SUPPLY_LOSS,
    VALVE_A_STUCK,
    VALVE_B_STUCK,
    Faults,
)
from airmotor_sim.driver.node_config import NODE_SPECS, NodeConfig
from airmotor_sim.driver.sensors import CommandDeadTime, Sample, SensorChain
from airmotor_sim.interfaces import LOAD_TORQUE, VALVE_A_COMMAND, VALVE_B_COMMAND
from airmotor_sim.physics.integrators import (
    RK4_STABLE_STEP,
    FixedStepIntegrator,
    NonFiniteStateError,
)
from airmotor_sim.physics.model import (
    M_EXHAUSTED,
    M_SUPPLIED,
    PHI,
    SPOOL_A,
    SPOOL_A_RATE,
    SPOOL_B,
    SPOOL_B_RATE,
    AirMotorModel,
    Mode,
    MotorState,
    ValveCommand,
)
from airmotor_sim.physics.params import PARAM_SPECS, MotorParams

#: A tick whose interval exceeds this many nominal periods counts as late (with batched
#: ticks: its nominal interval plus ``LATE_FACTOR - 1`` physics periods).
LATE_FACTOR = 1.5
#: Longest nominal interval in s of a batched tick (a publish period above it is split).
MAX_BATCH = 0.1
_MAX_BATCH_NS = round(MAX_BATCH * 1_000_000_000)
#: Batched ticks: the loop moves its publication times when more than this fraction of
#: the last :data:`ESCAPE_WINDOW` ticks were late (module docstring).
ESCAPE_LATE_FRACTION = 0.2
#: Ticks over which late ticks are counted for a move (1 s at the default publish rate).
ESCAPE_WINDOW = 100
#: Longest interval in s one tick integrates; the excess is dropped (and counted).
MAX_CATCH_UP = 0.25
#: A repeated warning or error (bad input on one topic, a non-finite state every tick)
#: is logged at most once per this many s, with the count of those left out.
LOG_THROTTLE_INTERVAL = 1.0
#: The most RK4 steps per simulated second the node takes on: at about a microsecond a
#: step (docs/performance.md) the physics then costs a fifth of a core. A motor whose
#: fastest rate needs more cannot keep real time.
MAX_STEPS_PER_SECOND = 2e5

_NS = 1_000_000_000


class Input(enum.Enum):
    """The inputs of the motor, valued by their default (relative) topic names."""

    VALVE_A = VALVE_A_COMMAND
    VALVE_B = VALVE_B_COMMAND
    LOAD_TORQUE = LOAD_TORQUE


#: The stuck-valve fault of each valve and the slots of its spool's position and velocity.
_STUCK = {Input.VALVE_A: (VALVE_A_STUCK, SPOOL_A, SPOOL_A_RATE),
          Input.VALVE_B: (VALVE_B_STUCK, SPOOL_B, SPOOL_B_RATE)}


@dataclass(frozen=True)
class LogEvent:
    """Something the node should log.

    Attributes
    ----------
    level : str
        'info', 'warn' or 'error'.
    text : str
        The message.
    """

    level: str
    text: str


#: Logged at start-up and when ``command_timeout`` is set to 0.
_WATCHDOG_OFF = LogEvent(
    'warn', 'command_timeout = 0: the valve watchdog is off, the valves keep the last '
            'command however old it is (for manual experiments; a controller should '
            'publish at a steady rate with the watchdog on)')


#: The throttle key of the non-finite state error.
_STATE_NON_FINITE = ('state', 'non-finite')


@dataclass
class _Throttle:
    last_ns: int | None = None
    suppressed: int = 0


def _spec_text(name: str, value: object) -> str:
    unit = {**PARAM_SPECS, **NODE_SPECS}[name].unit
    return f'{name} = {value!r}' + (f' {unit}' if unit and unit != '1' else '')


def check_integrable(params: MotorParams, config: NodeConfig) -> str | None:
    """Refuse a motor the node cannot integrate stably in real time; warn of one it only
    can most of the time.

    RK4 is stable for steps up to ``RK4_STABLE_STEP / rate``
    (:meth:`AirMotorModel.fast_rates`, the worst case of the estimate the node's RK4
    limits its step with). The viscous rate, the gas spring, the valve spools', the
    leakage's and the wall heat exchange's rates last as long as the motor runs: if one
    needs more than :data:`MAX_STEPS_PER_SECOND`, the physics cannot keep up with the
    clock. The valve-flow rate peaks only while a chamber settles at its port pressure
    with the valve wide open: beyond the bound there, ticks may be late for that while.

    Parameters
    ----------
    params : MotorParams
        The motor (validated).
    config : NodeConfig
        The loop settings (``physics_rate``, for the steps per tick; validated).

    Returns
    -------
    str or None
        A warning for the valve-flow case, else None.

    Raises
    ------
    ParameterError
        Naming the parameter that sets the fastest lasting rate (``inertia``,
        ``valve_bandwidth``, ``internal_leakage``, ``external_leakage`` or
        ``heat_transfer``), with the rate, the step it needs and
        the steps per tick at ``physics_rate``.
    """
    rates = AirMotorModel(params).fast_rates()
    # The lasting rates, with the parameter that sets each.
    lasting = {'viscous': ('viscous_friction / inertia', 'inertia'),
               'gas_spring': ('the gas-spring frequency', 'inertia'),
               'valve_spools': ('the valve spools\' rate', 'valve_bandwidth'),
               'leakage': ('the leakage\'s rate', 'internal_leakage'
                           if 2.0 * params.internal_leakage >= params.external_leakage
                           else 'external_leakage'),
               'wall_heat': ('the wall heat exchange\'s rate', 'heat_transfer')}
    fastest = max(lasting, key=rates.__getitem__)
    rate = rates[fastest]
    if rate / RK4_STABLE_STEP > MAX_STEPS_PER_SECOND:
        what, name = lasting[fastest]
        verdict = 'too small' if name == 'inertia' else 'too large'
        raise ParameterError(
            name, getattr(params, name),
            f'{verdict} for the node: {what} is {rate:.3g} 1/s, which needs RK4 steps of '
            f'{RK4_STABLE_STEP / rate:.2g} s or shorter, '
            f'{rate / RK4_STABLE_STEP * config.physics_period:.0f} per tick at '
            f'physics_rate {config.physics_rate:g} Hz (more than {MAX_STEPS_PER_SECOND:g} '
            f'per second cannot keep real time)')
    flow = rates['valve_flow']
    if flow / RK4_STABLE_STEP > MAX_STEPS_PER_SECOND:
        return (f'while a chamber of this motor settles at its port pressure with the valve '
                f'wide open, RK4 needs steps of {RK4_STABLE_STEP / flow:.2g} s (valve flow '
                f'rate {flow:.3g} 1/s), {flow / RK4_STABLE_STEP * config.physics_period:.0f} '
                f'per tick at physics_rate {config.physics_rate:g} Hz: ticks may be late then')
    return None


class MotorRuntime:
    """The motor driver core: model, state, inputs, watchdog and loop accounting.

    Parameters
    ----------
    params : MotorParams
        Validated model parameters.
    config : NodeConfig
        Validated loop settings.
    topics : Mapping[Input, str], optional
        Names of the inputs to use in messages (the node passes its resolved topic
        names); default: the relative topic names.
    wall_clock : callable, optional
        Monotonic wall clock in integer ns, for the achieved real-time factor
        (default :func:`time.monotonic_ns`).
    rng : random.Random, optional
        Draws how far the publication times move to escape late ticks (module
        docstring; default: seeded by the operating system).
    """

    def __init__(self, params: MotorParams, config: NodeConfig,
                 topics: Mapping[Input, str] | None = None,
                 wall_clock: Callable[[], int] = time.monotonic_ns,
                 rng: random.Random | None = None) -> None:
        self.params = params
        self.config = config
        warning = check_integrable(params, config)
        self.model = AirMotorModel(params)
        self.integrator = FixedStepIntegrator(self.model, config.max_step)
        self.state = self.model.initial_state()
        self.stats = LoopStats()
        self.recoveries = 0
        self._topics = {i: (topics or {}).get(i, i.value) for i in Input}
        self._inputs = {i: 0.0 for i in Input}
        # The inputs as a ValveCommand, built when first asked for after a change: every
        # assignment to _inputs resets it.
        self._command: ValveCommand | None = None
        self._last_valve_ns: int | None = None
        self._watchdog_tripped = False
        self._fault: str | None = None
        self._pending: tuple[MotorParams, NodeConfig] | None = None
        # The clock time of the state, and the clock and wall times of the last tick of
        # the loop (with batched ticks catch_up moves the first beyond the others).
        self._last_tick_ns: int | None = None
        self._last_wake_ns = 0
        self._last_tick_wall_ns = 0
        # The interval after which the next tick is due, from the last tick.
        self._nominal_ns = config.physics_period_ns
        #: Set by the node while its clock follows an external ``/clock`` (the node
        #: clock need not run at the wall clock's pace): then every period is ticked.
        self.external_clock = False
        self._next_publish_ns: int | None = None
        # Batched ticks: ticks and late ticks since the last escape check.
        self._rng = rng or random.Random()
        self._window_ticks = self._window_late = 0
        self._events: list[LogEvent] = []
        self._wall_clock = wall_clock
        # Lockstep: valve inputs that have not answered the last published state yet,
        # and whether the runtime carries on without waiting after a timeout.
        self._unanswered: set[Input] = set()
        self._running_free = False
        self._throttles: dict[tuple[object, str], _Throttle] = {}
        # Air drawn and exhausted before the last reset, in kg (the state's counters
        # restart at a reset).
        self._air_before_reset = [0.0, 0.0]
        self._report_mark: ReportMark | None = None
        # Sensors, command dead time and faults (off by default).
        self.sensors = SensorChain(config)
        self._dead_time = CommandDeadTime(config.command_delay)
        self.faults = Faults()
        self._held: dict[Input, float] = {}          # stuck valves: the opening they hold
        self._frozen: Sample | None = None           # sensor_freeze: the values it repeats
        self._last_measurement: Sample | None = None
        self._ground_truth: Sample | None = None
        #: The last sample handed out for publishing (None before the first).
        self.last_publication: Sample | None = None
        if warning:
            self._events.append(LogEvent('warn', warning))
        if config.command_timeout <= 0.0:
            self._events.append(_WATCHDOG_OFF)

    # Inputs -------------------------------------------------------------------------

    @property
    def command(self) -> ValveCommand:
        """The inputs the model integrates with now (watchdog, clamping, dead time and
        stuck valves applied)."""
        if self._command is None:                 # built once per change, not per tick
            inputs = {**self._inputs, **self._held} if self._held else self._inputs
            self._command = ValveCommand(inputs[Input.VALVE_A], inputs[Input.VALVE_B],
                                         inputs[Input.LOAD_TORQUE])
        return self._command

    def receive(self, which: Input, value: float, now_ns: int) -> None:
        """Take a new input value; it acts from the next tick on.

        A non-finite value is ignored (the last valid value stays); a spool
        displacement beyond ``max_spool_displacement`` is clamped. Both give a warning
        at most once per :data:`LOG_THROTTLE_INTERVAL` per input. A valve command
        feeds the watchdog and, if the watchdog had closed the valves, reopens control.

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
            self._log_throttled('warn', (which, 'non-finite'), now_ns,
                                 f'ignored non-finite value {value!r} on {topic} '
                                 f'(keeping {self._inputs[which]!r})')
            return
        if which is not Input.LOAD_TORQUE:
            limit = self.params.max_spool_displacement
            if abs(value) > limit:
                clamped = math.copysign(limit, value)
                self._log_throttled('warn', (which, 'clamped'), now_ns,
                                     f'clamped {value!r} m on {topic} to {clamped!r} m '
                                     f'(max_spool_displacement)')
                value = clamped
            self._last_valve_ns = now_ns
            if self._watchdog_tripped:
                self._watchdog_tripped = False
                self._events.append(LogEvent('info', f'valve commands resumed ({topic})'))
            if self._dead_time.delay_ns > 0:
                self._dead_time.push(which, value, now_ns)
                return
        self._inputs[which] = value
        self._command = None

    def _answer(self, which: Input) -> None:
        self._unanswered.discard(which)
        if self._running_free:
            self._running_free = False
            self._events.append(LogEvent('info', f'lockstep resumed: {self._topics[which]} '
                                              'answered'))

    @property
    def awaiting_answer(self) -> bool:
        """Lockstep: True while a valve topic has not answered the last published state.

        A valve command counts as the answer whatever its value (a non-finite one is
        then ignored as usual); the load torque is not part of the answer.
        """
        return bool(self._unanswered)

    def lockstep_timed_out(self, waited: float) -> None:
        """Lockstep: the answer did not come; carry on with the last command, unpaced.

        Until the next valve command arrives, states are published without waiting for
        an answer; then lockstep resumes (both are reported as events).

        Parameters
        ----------
        waited : float
            Wall time waited, in s (for the message).
        """
        missing = ', '.join(self._topics[i] for i in Input if i in self._unanswered)
        self._unanswered.clear()
        self._running_free = True
        command = self.command
        self._events.append(LogEvent(
            'warn', f'lockstep: no command on {missing} within {waited:g} s (lockstep_timeout) '
                    f'answering the state at t = {self.state.t:.6f} s; carrying on with the '
                    f'last command (valve_a = {command.valve_a:g} m, valve_b = '
                    f'{command.valve_b:g} m) until the controller answers'))

    def hold(self) -> None:
        """Close both valves and hold the model's time until the next tick.

        For a managed node leaving and entering the active state: the valves close,
        the watchdog and lockstep forget the last command, and on the node clock the
        next tick starts the loop timing afresh instead of integrating the time held
        (on the simulated clock time did not advance). State and load torque stay.
        """
        self._inputs[Input.VALVE_A] = self._inputs[Input.VALVE_B] = 0.0
        self._command = None
        self._last_valve_ns = None
        self._watchdog_tripped = False
        self._dead_time.clear()
        self._unanswered.clear()
        self._running_free = False
        if not self.config.publish_clock:
            self._last_tick_ns = None

    def _log_throttled(self, level: str, key: tuple[object, str], now_ns: int,
                       text: str) -> None:
        throttle = self._throttles.setdefault(key, _Throttle())
        if (throttle.last_ns is not None
                and now_ns - throttle.last_ns < LOG_THROTTLE_INTERVAL * _NS):
            throttle.suppressed += 1
            return
        if throttle.suppressed:
            kind = 'error' if level == 'error' else 'warning'
            text += f' ({throttle.suppressed} more since the last such {kind})'
        self._events.append(LogEvent(level, text))
        throttle.last_ns, throttle.suppressed = now_ns, 0

    # Parameters ----------------------------------------------------------------------

    def request(self, params: MotorParams, config: NodeConfig) -> None:
        """Schedule validated parameters to take effect at the start of the next tick.

        Parameters
        ----------
        params : MotorParams
            The complete new model parameter set (validated).
        config : NodeConfig
            The complete new loop settings (validated).
        """
        self._pending = (params, config)

    def _apply_pending(self) -> None:
        params, config = self._pending
        self._pending = None
        changes = [_spec_text(f.name, getattr(params, f.name)) for f in fields(MotorParams)
                   if getattr(params, f.name) != getattr(self.params, f.name)]
        changes += [_spec_text(f.name, getattr(config, f.name)) for f in fields(NodeConfig)
                    if getattr(config, f.name) != getattr(self.config, f.name)]
        if (params, config.physics_rate) != (self.params, self.config.physics_rate):
            warning = check_integrable(params, config)
            if warning:
                self._events.append(LogEvent('warn', warning))
        if params != self.params:
            self.params = params
            self.model = AirMotorModel(params)
            self.state = self._rebase(self.state)
        watchdog_turned_off = config.command_timeout <= 0.0 < self.config.command_timeout
        self.config = config
        self.integrator = FixedStepIntegrator(self.model, config.max_step)
        if changes:
            self._events.append(LogEvent('info', 'parameters applied: ' + ', '.join(changes)))
        if watchdog_turned_off:
            self._events.append(_WATCHDOG_OFF)

    def _rebase(self, state: MotorState) -> MotorState:
        """Carry a state over to a new model: continuous state kept, mode re-derived.

        phi, omega, pressures, chamber masses and air counters carry over; the sector
        and the stiction mode are recomputed because geometry and friction may differ.
        """
        a_drives = state.mode.a_drives
        sector = self.model.geometry.sector_of(state.x[PHI], a_drives)
        mode = self.model.settle_mode(state.x, Mode(sector, a_drives, stuck=False),
                                      self.command)
        return MotorState(state.t, state.x, mode)

    # The loop ------------------------------------------------------------------------

    def tick(self, now_ns: int) -> Sample | None:
        """Run one tick of the physics loop at node-clock time ``now_ns``.

        Applies pending parameters, advances the state by the time elapsed since the
        previous tick (see the module docstring for late and dropped time) and decides
        whether a sample is due for publishing.

        Parameters
        ----------
        now_ns : int
            Node-clock time in ns.

        Returns
        -------
        Sample or None
            The state to publish, stamped ``now_ns``, when a publication is due.
        """
        if self._pending is not None:
            self._apply_pending()
        wall_ns = self._wall_clock()
        if self._last_tick_ns is None:
            self._last_tick_ns = self._last_wake_ns = now_ns
            self._last_tick_wall_ns = wall_ns
            if self._report_mark is None:
                self._report_mark = self._mark(now_ns)
            return self._end_tick(now_ns, self.batches_ticks)
        if (now_ns < self._last_tick_ns or (now_ns - self._last_wake_ns)
                - (wall_ns - self._last_tick_wall_ns) > MAX_CATCH_UP * _NS):
            self.restart_timing(now_ns)
            return self._end_tick(now_ns, self.batches_ticks)
        interval = (now_ns - self._last_wake_ns) / _NS
        if interval == 0.0:
            return None
        for which, value in self._dead_time.due(self._last_tick_ns):
            self._inputs[which] = value
            self._command = None
        elapsed = (now_ns - self._last_tick_ns) / _NS
        self._last_wake_ns, self._last_tick_wall_ns = now_ns, wall_ns
        stats = self.stats
        stats.ticks += 1
        stats.longest_interval = max(stats.longest_interval, interval)
        stats.recent_intervals.append(interval)
        period = self.config.physics_period
        nominal = self._nominal_ns / _NS
        late = interval > nominal + (LATE_FACTOR - 1.0) * period
        if late:
            stats.late_ticks += 1
            stats.lateness += interval - nominal
        duration = min(elapsed, MAX_CATCH_UP)
        stats.dropped += elapsed - duration
        batched = self.batches_ticks
        self._integrate(now_ns, duration, batched)
        return self._end_tick(now_ns, batched, late)

    def _end_tick(self, now_ns: int, batched: bool, late: bool | None = None) -> Sample | None:
        """Decide the publication of a tick and when the next tick is due (``late``: of a
        tick that advanced the state, whether it was late)."""
        sample = self._publication(now_ns)
        if batched and late is not None:
            self._escape_late_ticks(late)
        # Batched: until the next publication on its grid, even where that is less than
        # a physics period away (a tick that woke late, a publish period of one physics
        # period), so that the publish rate stays exact; _publication keeps it ahead.
        self._nominal_ns = (min(self._next_publish_ns - now_ns, _MAX_BATCH_NS) if batched
                            else self.config.physics_period_ns)
        return sample

    def _escape_late_ticks(self, late: bool) -> None:
        """Count a batched tick; move the publication times after too many late ones."""
        self._window_ticks += 1
        self._window_late += late
        if self._window_ticks < ESCAPE_WINDOW:
            return
        late_ticks, self._window_ticks, self._window_late = self._window_late, 0, 0
        periods = self.config.publish_period_ns // self.config.physics_period_ns
        if late_ticks <= ESCAPE_LATE_FRACTION * ESCAPE_WINDOW or periods < 2:
            return
        shift_ns = self._rng.randint(1, periods - 1) * self.config.physics_period_ns
        self._next_publish_ns += shift_ns
        self.stats.grid_moves += 1
        self._events.append(LogEvent(
            'info', f'{late_ticks} of the last {ESCAPE_WINDOW} ticks were late: publication '
                    f'times moved {shift_ns / 1e6:g} ms later, away from what keeps the '
                    'cores busy then'))

    def _integrate(self, until_ns: int, duration: float, batched: bool) -> None:
        """Advance the state by ``duration`` s to the clock time ``until_ns``.

        If the watchdog's deadline falls in the interval, the valves close from the
        start of the physics period it falls in (with a tick per period: from the
        start of the tick).
        """
        self.stats.periods += duration / self.config.physics_period if batched else 1.0
        deadline = self._watchdog_deadline_ns()
        if deadline is not None and deadline < until_ns:
            period_ns = self.config.physics_period_ns
            first = max(0, deadline - self._last_tick_ns) // period_ns * period_ns / _NS
            if 0.0 < first < duration:
                self.advance(first)
                duration -= first
            self._run_watchdog(until_ns)
        self.advance(duration)
        self._last_tick_ns = until_ns

    @property
    def batches_ticks(self) -> bool:
        """True when the loop may tick once per publication (module docstring)."""
        config = self.config
        return config.batch_ticks and not (
            config.publish_clock or config.lockstep or config.command_delay > 0.0
            or self.sensors.observes_ticks or SUPPLY_LOSS in self.faults
            or self.external_clock)

    @property
    def loop_rate_setting(self) -> float:
        """Ticks per second the loop is due to run, Hz: with batched ticks the publish
        rate, at least 1 / :data:`MAX_BATCH`; else the physics rate."""
        config = self.config
        return (max(config.publish_rate, 1.0 / MAX_BATCH) if self.batches_ticks
                else config.physics_rate)

    def next_tick_delay(self, now_ns: int) -> float:
        """Return the time in s from ``now_ns`` until the next tick is due (0: now).

        Parameters
        ----------
        now_ns : int
            Node-clock time in ns.

        Returns
        -------
        float
            With batched ticks: until the next publication, at most :data:`MAX_BATCH`
            after the last tick; else until one physics period after the last tick.
        """
        if self._last_tick_ns is None:
            return 0.0
        return max(0.0, (self._last_wake_ns + self._nominal_ns - now_ns) / _NS)

    def catch_up(self, now_ns: int) -> None:
        """With batched ticks, run the physics periods due by ``now_ns`` now.

        Called before anything that changes what is integrated takes effect (an input,
        a reset, a fault, a parameter change): the state is advanced over the whole
        physics periods since the last tick that end before ``now_ns``, so the change
        acts from the period it arrived in, as with a tick per period (a change that
        arrives at a tick's time acts from the tick before). Parameters requested
        before are applied first, as the first tick after their request would. Nothing
        is done with a tick per period, before the first tick, or over an interval the
        next tick must judge (the clock went back, or more than :data:`MAX_CATCH_UP`
        elapsed).

        Parameters
        ----------
        now_ns : int
            Node-clock time in ns.
        """
        if self._last_tick_ns is None or not self.batches_ticks:
            return
        if self._pending is not None:
            self._apply_pending()
            if not self.batches_ticks:
                return
        period_ns = self.config.physics_period_ns
        elapsed_ns = now_ns - self._last_tick_ns
        if elapsed_ns <= period_ns or now_ns - self._last_wake_ns > MAX_CATCH_UP * _NS:
            return
        # The periods that end before the arrival: one that ends at it is the period the
        # change arrived in, as a tick at that time would take it before integrating.
        until_ns = self._last_tick_ns + (elapsed_ns - 1) // period_ns * period_ns
        self._integrate(until_ns, (until_ns - self._last_tick_ns) / _NS, batched=True)

    def restart_timing(self, now_ns: int, cause: str = '') -> None:
        """Take a jump of the node clock to ``now_ns``: restart the timing there.

        The time since the last tick is not integrated and not counted as late or
        dropped; the publish grid restarts; the clock times the runtime keeps move by
        the jump. One warning says by how much the clock jumped (and why, if given).
        Called by :meth:`tick` for a jump it sees, and by the node for one rclpy
        reports (a change of time source is seen even when the times are close).

        Parameters
        ----------
        now_ns : int
            Node-clock time after the jump, ns.
        cause : str
            What made the clock jump, for the message (empty: unknown).
        """
        if self._last_tick_ns is None:           # no timing yet: the first tick starts it
            return
        jump = now_ns - self._last_tick_ns
        direction = 'forward' if jump >= 0 else 'back'
        self._events.append(LogEvent(
            'warn', f'node clock jumped {direction} by {abs(jump) / _NS:.6f} s'
                    + (f' ({cause})' if cause else '') + '; restarting the loop timing'))
        self._last_tick_ns = self._last_wake_ns = now_ns
        self._last_tick_wall_ns = self._wall_clock()
        self._nominal_ns = self.config.physics_period_ns
        self._next_publish_ns = None
        self._dead_time.shift(jump)
        self.sensors.restart()
        if self._last_valve_ns is not None:
            self._last_valve_ns += jump
        for throttle in self._throttles.values():
            if throttle.last_ns is not None:
                throttle.last_ns += jump
        if self._report_mark is not None:
            self._report_mark = replace(self._report_mark,
                                        clock_ns=self._report_mark.clock_ns + jump)

    @property
    def clock_ns(self) -> int:
        """Time of the last tick in ns (0 before the first): the simulated clock's reading."""
        return 0 if self._last_tick_ns is None else self._last_tick_ns

    def tick_simulated(self) -> Sample | None:
        """Run one tick on the simulated clock: advance it and the state by one period.

        The first tick is at time 0 and publishes the initial state.

        Returns
        -------
        Sample or None
            As :meth:`tick`.
        """
        if self._last_tick_ns is None:
            return self.tick(0)
        return self.tick(self._last_tick_ns + self.config.physics_period_ns)

    def _publication(self, now_ns: int) -> Sample | None:
        truth = None
        if self.sensors.observes_ticks:
            truth = self.sample(now_ns)
            self.sensors.observe(truth)
        period_ns = self.config.publish_period_ns
        due = self._next_publish_ns
        if due is not None and now_ns < due:
            return None
        # On schedule: keep the grid, so the mean rate is exact. More than a period
        # behind (late ticks, or the first tick): restart the grid from now.
        self._next_publish_ns = (due + period_ns if due is not None and now_ns - due < period_ns
                                 else now_ns + period_ns)
        truth = truth or self.sample(now_ns)
        if self.config.sensors_on:
            self._ground_truth = truth
        sample = self._faulted(self.sensors.measure(truth))
        if sample is None:
            return None
        self.stats.publications += 1
        if self.config.lockstep and not self._running_free:
            self._unanswered = {Input.VALVE_A, Input.VALVE_B}
        self.last_publication = sample
        return sample

    def _faulted(self, measured: Sample | None) -> Sample | None:
        """Return what is published of a measurement with the faults injected now."""
        if measured is not None:
            self._last_measurement = measured
        if not self.faults:
            return measured
        if FEEDBACK_LOSS in self.faults:
            return None
        if SENSOR_FREEZE in self.faults and measured is not None:
            self._frozen = self._frozen or measured
            return replace(self._frozen, stamp_ns=measured.stamp_ns)
        return measured

    def take_ground_truth(self) -> Sample | None:
        """Return, once, the true state of the last publication due (with sensor models on).

        Returns
        -------
        Sample or None
            Stamped with the time of the state; None if no publication was due since
            the last call, or every sensor model is off (then the measurement is the
            truth). It is returned whether or not the measurement was published (a
            ``feedback_loss`` does not stop it).
        """
        truth, self._ground_truth = self._ground_truth, None
        return truth

    def _watchdog_deadline_ns(self) -> int | None:
        """Return the clock time after which the watchdog trips (None: it cannot)."""
        timeout = self.config.command_timeout
        if timeout <= 0.0 or self._watchdog_tripped or self._last_valve_ns is None:
            return None
        return self._last_valve_ns + round(timeout * _NS)

    def _run_watchdog(self, now_ns: int) -> None:
        deadline = self._watchdog_deadline_ns()
        if deadline is None or now_ns <= deadline:
            return
        timeout = self.config.command_timeout
        self._watchdog_tripped = True
        self._inputs[Input.VALVE_A] = self._inputs[Input.VALVE_B] = 0.0
        self._command = None
        self._dead_time.clear()
        self._events.append(LogEvent(
            'warn', f'no valve command for {timeout:g} s (command_timeout): both valves '
                    'closed until the next command'))

    def advance(self, duration: float) -> MotorState:
        """Integrate the state over ``duration`` s with the current inputs.

        A non-finite state (:class:`NonFiniteStateError`, or a non-finite air
        counter) is never kept: the valves close, the state goes back to the initial
        state, an error is reported (while the cause recurs, at most once per
        :data:`LOG_THROTTLE_INTERVAL`, with the count of those left out) and the
        diagnostics level stays ERROR until :meth:`reset`.

        Parameters
        ----------
        duration : float
            Interval in s (>= 0).

        Returns
        -------
        MotorState
            The new state.
        """
        try:
            state = self.integrator.advance(self.state, self.command, duration,
                                            self._disturbed_constants())
            # The integrator checks phi, omega and the pressures. Of the bookkeeping
            # states, the air counters are published (diagnostics); the chamber masses
            # are neither published nor fed back into the dynamics.
            if not (math.isfinite(state.x[M_SUPPLIED]) and math.isfinite(state.x[M_EXHAUSTED])):
                raise NonFiniteStateError(f'non-finite air counter at t = {state.t:.6f} s: '
                                          f'{state.x[M_SUPPLIED]!r}, {state.x[M_EXHAUSTED]!r}')
        except NonFiniteStateError as exc:
            self.recoveries += 1
            self._fault = str(exc)
            self._restart()
            # A cause that stays (a load no step can follow) recurs every tick.
            self._log_throttled('error', _STATE_NON_FINITE, self.clock_ns,
                                f'{exc}; valves closed and state reset to the initial state')
        else:
            self.state = state
        return self.state

    def _disturbed_constants(self) -> tuple | None:
        """Return the model's constants as the faults injected now make them, or None
        without a fault that changes the plant (the integrator is not rebuilt: only the
        constants differ, so its compiled kernel and tolerances serve)."""
        faults = self.faults
        if SUPPLY_LOSS not in faults and LEAK not in faults:
            return None
        return self.model.disturbed_constants(
            self.supply_pressure, self.config.fault_leak_conductance if LEAK in faults else 0.0)

    @property
    def supply_pressure(self) -> float:
        """The supply pressure in force now in Pa (falling while ``supply_loss`` is injected)."""
        p = self.params
        return self.faults.supply_pressure(self.state.t, p.supply_pressure, p.exhaust_pressure,
                                           self.config.fault_time_constant)

    def _restart(self) -> None:
        x = self.state.x
        if math.isfinite(x[M_SUPPLIED]) and math.isfinite(x[M_EXHAUSTED]):
            self._air_before_reset[0] += x[M_SUPPLIED]
            self._air_before_reset[1] += x[M_EXHAUSTED]
        self.state = self.model.initial_state(self.state.t)
        self._inputs[Input.VALVE_A] = self._inputs[Input.VALVE_B] = 0.0
        self._command = None
        self._last_valve_ns = None
        self._watchdog_tripped = False
        self._dead_time.clear()
        self.sensors.restart()

    def reset(self) -> MotorState:
        """Go back to the initial state with both valves closed; clear a latched fault
        and every injected fault.

        The load torque is kept: it is the environment's, not the driver's.

        Returns
        -------
        MotorState
            The new state.
        """
        for name in self.faults.active:
            self.set_fault(name, False)
        self._restart()
        self._fault = None
        self._throttles.pop(_STATE_NON_FINITE, None)      # a new fault is reported at once
        self._events.append(LogEvent('info', 'reset to the initial state, valves closed'))
        return self.state

    def set_fault(self, name: str, injected: bool) -> str:
        """Inject (``injected`` True) or clear a fault; it acts from the next tick on.

        A change is logged once (an event); setting a fault to what it is changes
        nothing. See :mod:`airmotor_sim.driver.faults` for what each fault does.

        Parameters
        ----------
        name : str
            One of :data:`airmotor_sim.driver.faults.FAULTS`.
        injected : bool
            True to inject, False to clear.

        Returns
        -------
        str
            What was done, one line (the answer of the node's service).

        Raises
        ------
        UnknownFaultError
            If ``name`` is not a fault (nothing changes).
        """
        if not self.faults.set(name, injected, self.state.t):
            return f'{name} already {"injected" if injected else "clear"}'
        for which, (fault, position, rate) in _STUCK.items():
            if fault != name:
                continue
            if injected:
                # The spool stops where it is: position held, velocity 0.
                x = self.state.x
                self._held[which] = x[position]
                self._command = None
                self.state = MotorState(self.state.t, x[:rate] + (0.0,) + x[rate + 1:],
                                        self.state.mode)
            else:
                del self._held[which]
                self._command = None
        if name == SENSOR_FREEZE:
            self._frozen = self._last_measurement if injected else None
        if injected:
            text = f'fault injected: {name} ({DESCRIPTIONS[name]})'
            self._events.append(LogEvent('warn', text))
        else:
            text = f'fault cleared: {name}'
            self._events.append(LogEvent('info', text))
        return text

    @property
    def fault(self) -> str | None:
        """The latched fault (a non-finite state), None until one and after :meth:`reset`."""
        return self._fault

    # Outputs -------------------------------------------------------------------------

    def sample(self, stamp_ns: int) -> Sample:
        """Return the current state's outputs stamped ``stamp_ns``."""
        state = self.state
        out = self.model.outputs(state, self.command)
        return Sample(stamp_ns, state.phi, state.omega, out.torque, state.p_a, state.p_b,
                      out.temperature_a, out.temperature_b)

    def air_consumed(self) -> tuple[float, float]:
        """Return the air drawn from supply and given to exhaust since start, in kg."""
        x = self.state.x
        return (self._air_before_reset[0] + x[M_SUPPLIED],
                self._air_before_reset[1] + x[M_EXHAUSTED])

    def drain_events(self) -> list[LogEvent]:
        """Return and forget the events since the last call."""
        events, self._events = self._events, []
        return events

    def _mark(self, now_ns: int) -> ReportMark:
        stats = self.stats
        return ReportMark(now_ns, stats.ticks, stats.periods, stats.publications,
                          self.air_consumed()[0], stats.dropped, self.state.t,
                          self._wall_clock())

    def diagnostics(self, now_ns: int) -> Diagnostics:
        """Summarise the loop and the motor since the previous call.

        Parameters
        ----------
        now_ns : int
            Node-clock time in ns.

        Returns
        -------
        Diagnostics
            The status of :func:`~airmotor_sim.driver.diagnostics.report`; the
            window's longest interval and percentile restart afterwards.
        """
        supplied, exhausted = self.air_consumed()
        now_mark = self._mark(now_ns)
        mark, self._report_mark = self._report_mark or now_mark, now_mark
        timeout = self.config.command_timeout
        if timeout <= 0.0:
            watchdog = 'disabled'
        elif self._watchdog_tripped:
            watchdog = 'tripped: valves closed'
        elif self._last_valve_ns is None:
            watchdog = 'armed, no command yet'
        else:
            watchdog = 'ok'
        if not self.config.lockstep:
            lockstep = 'off'
        elif self._running_free:
            lockstep = 'running free: no answer within lockstep_timeout'
        else:
            lockstep = 'on'
        command = self.command
        status = report(ReportInputs(
            params=self.params, config=self.config, stats=self.stats, previous=mark,
            now=now_mark, state=self.state, command=command,
            outputs=self.model.outputs(self.state, command), supplied=supplied,
            exhausted=exhausted, watchdog=watchdog,
            command_age=('never' if self._last_valve_ns is None
                         else f'{(now_ns - self._last_valve_ns) / _NS:.3f}'),
            lockstep=lockstep, last_tick_ns=self._last_tick_ns, batched=self.batches_ticks,
            loop_rate_setting=self.loop_rate_setting, recoveries=self.recoveries,
            fault=self._fault, watchdog_tripped=self._watchdog_tripped,
            faults=self.faults.active, supply_pressure=self.supply_pressure))
        self.stats.longest_interval = 0.0
        self.stats.recent_intervals.clear()
        return status
