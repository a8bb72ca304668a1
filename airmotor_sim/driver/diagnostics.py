"""The motor's diagnostics report: loop counters and what a /diagnostics status says.

:class:`~airmotor_sim.driver.runtime.MotorRuntime` keeps the counters
(:class:`LoopStats`) and takes a :class:`ReportMark` at every report; :func:`report`
turns the counters, the marks and the motor's state into one status: level, summary
and the key/value pairs motor_node publishes (values as text). No clock is read here
and nothing is changed: the report is a function of its inputs.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from dataclasses import dataclass, field

from airmotor_sim.driver.node_config import NodeConfig
from airmotor_sim.physics.model import MotorOutputs, MotorState, ValveCommand
from airmotor_sim.physics.params import PARAM_SPECS, MotorParams

#: On the simulated clock, diagnostics warn when the achieved real-time factor is below
#: this fraction of ``real_time_factor`` (not in lockstep, which waits by design).
SLOW_FACTOR = 0.9
#: The report's 'loop' value: how the physics loop ticks (driver.loop_clock, "Batched ticks").
LOOP_BATCHED = 'a tick per publication (batched)'
LOOP_PER_PERIOD = 'a tick per physics period'
#: The report's 'clock' value: which clock drives the node (its own simulated clock,
#: which it publishes; an external /clock it follows with use_sim_time; the system clock).
CLOCK_SIMULATED = 'simulated, on /clock'
CLOCK_EXTERNAL = 'external /clock (use_sim_time)'
CLOCK_SYSTEM = 'node clock (system)'
#: On an external clock, diagnostics warn when /clock has not moved for longer than
#: this, s of wall time (or never has).
CLOCK_SILENCE = 1.0
#: Tick intervals kept for the 99th percentile of a diagnostics report.
INTERVAL_WINDOW = 10_000

_NS = 1_000_000_000


class Level(enum.IntEnum):
    """Diagnostic level, numerically equal to diagnostic_msgs/DiagnosticStatus levels."""

    OK = 0
    WARN = 1
    ERROR = 2


@dataclass(frozen=True)
class Diagnostics:
    """One diagnostic status: level, summary and key/value pairs (values as text)."""

    level: Level
    message: str
    values: tuple[tuple[str, str], ...]


@dataclass
class LoopStats:
    """Counters of the physics loop since start.

    Attributes
    ----------
    ticks : int
        Ticks of the loop that advanced the state.
    periods : float
        Physics periods integrated: one per tick with a tick per period; with batched
        ticks, the time integrated in physics periods.
    late_ticks : int
        Ticks whose interval exceeded their nominal interval by more than
        ``LATE_FACTOR - 1`` physics periods (with a tick per period: ``LATE_FACTOR``
        periods).
    lateness : float
        Sum over late ticks of (interval - nominal interval), in s.
    dropped : float
        Time in s not integrated because a tick exceeded ``MAX_CATCH_UP``.
    publications : int
        Samples handed out for publishing.
    grid_moves : int
        Times the batched loop moved its publication times to escape late ticks
        (:data:`airmotor_sim.driver.loop_clock.ESCAPE_LATE_FRACTION`).
    longest_interval : float
        Longest tick interval in s since the last diagnostics report.
    recent_intervals : deque of float
        Tick intervals in s since the last diagnostics report (the newest
        ``INTERVAL_WINDOW``), for the percentile of the report.
    """

    ticks: int = 0
    periods: float = 0.0
    late_ticks: int = 0
    lateness: float = 0.0
    dropped: float = 0.0
    publications: int = 0
    grid_moves: int = 0
    longest_interval: float = 0.0
    recent_intervals: deque = field(default_factory=lambda: deque(maxlen=INTERVAL_WINDOW))


@dataclass(frozen=True)
class ReportMark:
    """The counters at a diagnostics report, to take the next report's rates from."""

    clock_ns: int           # node (or simulated) clock
    ticks: int
    periods: float
    publications: int
    supplied: float         # air supplied, kg
    dropped: float          # dropped time, s
    simulated: float        # simulated time, s
    wall_ns: int            # monotonic wall clock


@dataclass(frozen=True)
class ReportInputs:
    """Everything a report is made of.

    Attributes
    ----------
    params, config : MotorParams, NodeConfig
        The parameters in force.
    stats : LoopStats
        The loop's counters.
    previous, now : ReportMark
        The counters at the previous report and now.
    state, command, outputs : MotorState, ValveCommand, MotorOutputs
        The motor's state, the inputs in force and the quantities derived from both.
    supplied, exhausted : float
        Air drawn from the supply and given to the exhaust since start, kg.
    watchdog, command_age, lockstep : str
        The watchdog's state, the age of the last valve command, the lockstep state,
        as the report shows them.
    last_tick_ns : int or None
        Clock time of the state, ns (None before the first tick).
    batched : bool
        True while the loop ticks once per publication (batched ticks).
    loop_rate_setting : float
        Ticks per second the loop is due to run, Hz
        (:meth:`~airmotor_sim.driver.loop_clock.LoopClock.loop_rate`).
    recoveries : int
        Non-finite states recovered from.
    latched_error : str or None
        The latched error of a non-finite state, if any.
    watchdog_tripped : bool
        True while the watchdog holds the valves closed.
    faults : tuple of str
        The injected faults (:mod:`airmotor_sim.driver.faults`).
    supply_pressure : float
        The supply pressure in force, Pa (below the parameter during a supply loss).
    external_clock : bool
        True while the node clock follows an external ``/clock``.
    clock_silence : float
        On an external clock: wall time in s since ``/clock`` last moved (inf: never).
    """

    params: MotorParams
    config: NodeConfig
    stats: LoopStats
    previous: ReportMark
    now: ReportMark
    state: MotorState
    command: ValveCommand
    outputs: MotorOutputs
    supplied: float
    exhausted: float
    watchdog: str
    command_age: str
    lockstep: str
    last_tick_ns: int | None
    batched: bool
    loop_rate_setting: float
    recoveries: int
    latched_error: str | None
    watchdog_tripped: bool
    faults: tuple[str, ...]
    supply_pressure: float
    external_clock: bool
    clock_silence: float


def clock_text(inputs: ReportInputs) -> str:
    """Return which clock drives the node, as the report's 'clock' value shows it."""
    if inputs.config.publish_clock:
        return CLOCK_SIMULATED
    return CLOCK_EXTERNAL if inputs.external_clock else CLOCK_SYSTEM


def percentile_text(values: deque, fraction: float) -> str:
    """Return the ``fraction`` quantile of ``values`` formatted in s ('n/a' if empty)."""
    if not values:
        return 'n/a'
    ordered = sorted(values)
    return f'{ordered[min(len(ordered) - 1, int(fraction * len(ordered)))]:.6f}'


def sensor_text(config: NodeConfig) -> str:
    """Return the sensor models in force as the report shows them ('off' if none)."""
    parts = [f'{label} {value:g} {unit}'.rstrip() for label, value, unit in (
        ('encoder counts/rev', config.encoder_counts_per_rev, ''),
        ('velocity noise std', config.velocity_noise_std, 'rad/s'),
        ('pressure noise std', config.pressure_noise_std, 'Pa'),
        ('pressure sensor bandwidth', config.pressure_sensor_bandwidth, 'Hz'),
        ('sensor delay', config.sensor_delay, 's'),
        ('command delay', config.command_delay, 's')) if value]
    if config.velocity_noise_std or config.pressure_noise_std:
        parts.append(f'noise seed {config.noise_seed}')
    return ', '.join(parts) or 'off'


def report(inputs: ReportInputs) -> Diagnostics:
    """Return the diagnostic status of the motor over the window since the previous report.

    Parameters
    ----------
    inputs : ReportInputs
        Counters, marks and state.

    Returns
    -------
    Diagnostics
        ERROR while a non-finite recovery is latched, WARN while an external ``/clock``
        has not moved for more than :data:`CLOCK_SILENCE` (or never has), while faults
        are injected
        (naming them), while the watchdog holds the valves closed, when time was dropped
        in the window, or when the simulated clock ran at less than :data:`SLOW_FACTOR`
        of ``real_time_factor``; OK otherwise.
    """
    stats, mark, now, config = inputs.stats, inputs.previous, inputs.now, inputs.config
    state, command, out = inputs.state, inputs.command, inputs.outputs
    window = (now.clock_ns - mark.clock_ns) / _NS
    clock = clock_text(inputs)
    wall_window = (now.wall_ns - mark.wall_ns) / _NS
    achieved = (state.t - mark.simulated) / wall_window if wall_window > 0 else math.nan

    def rate(count: float) -> str:
        return f'{count / window:.1f}' if window > 0 else 'n/a'

    values = [
        ('clock', clock),
        ('real time factor', 'n/a' if math.isnan(achieved) else f'{achieved:.3f}'),
        ('real time factor setting', config.real_time_factor_text),
        ('lockstep', inputs.lockstep),
        ('physics rate [Hz]', rate(stats.periods - mark.periods)),
        ('physics rate setting [Hz]', f'{config.physics_rate:g}'),
        ('loop', LOOP_BATCHED if inputs.batched else LOOP_PER_PERIOD),
        ('loop rate [Hz]', rate(stats.ticks - mark.ticks)),
        ('loop rate setting [Hz]', f'{inputs.loop_rate_setting:g}'),
        ('publish rate [Hz]', rate(stats.publications - mark.publications)),
        ('publish rate setting [Hz]', f'{config.publish_rate:g}'),
        ('ticks', str(stats.ticks)),
        ('late ticks', str(stats.late_ticks)),
        ('publication times moved', str(stats.grid_moves)),
        ('lateness [s]', f'{stats.lateness:.6f}'),
        ('longest tick interval [s]', f'{stats.longest_interval:.6f}'),
        ('tick interval p99 [s]', percentile_text(stats.recent_intervals, 0.99)),
        ('dropped time [s]', f'{stats.dropped:.6f}'),
        ('simulated time [s]', f'{state.t:.6f}'),
        ('clock time of the state [s]', ('n/a' if inputs.last_tick_ns is None
                                         else f'{inputs.last_tick_ns / _NS:.6f}')),
        ('last valve command age [s]', inputs.command_age),
        ('watchdog', inputs.watchdog),
        ('valve_a [m]', f'{command.valve_a:g}'),
        ('valve_b [m]', f'{command.valve_b:g}'),
        ('load torque [N m]', f'{command.load_torque:g}'),
        *((('spool A [m]', f'{out.spool_a:.6g}'), ('spool B [m]', f'{out.spool_b:.6g}'))
          if inputs.params.valve_bandwidth > 0.0 else ()),
        ('position [rad]', f'{state.phi:.6f}'),
        ('velocity [rad/s]', f'{state.omega:.6f}'),
        ('pressure A [Pa]', f'{state.p_a:.1f}'),
        ('pressure B [Pa]', f'{state.p_b:.1f}'),
        *((('temperature A [K]', f'{out.temperature_a:.2f}'),
           ('temperature B [K]', f'{out.temperature_b:.2f}'))
          if inputs.params.thermal_model == 'energy' else ()),
        ('volume A [m^3]', f'{out.v_a:.6e}'),
        ('volume B [m^3]', f'{out.v_b:.6e}'),
        ('mass flow A [kg/s]', f'{out.mdot_a:.6e}'),
        ('mass flow B [kg/s]', f'{out.mdot_b:.6e}'),
        ('air supplied [kg]', f'{inputs.supplied:.6e}'),
        ('air exhausted [kg]', f'{inputs.exhausted:.6e}'),
        ('air consumption [kg/s]', (f'{(inputs.supplied - mark.supplied) / window:.6e}'
                                    if window > 0 else 'n/a')),
        ('non-finite recoveries', str(inputs.recoveries)),
        ('sensor models', sensor_text(config)),
        ('faults injected', ', '.join(inputs.faults) or 'none'),
        *((('supply pressure in force [Pa]', f'{inputs.supply_pressure:.1f}'),)
          if inputs.supply_pressure != inputs.params.supply_pressure else ()),
    ]
    values += [(name, str(getattr(inputs.params, name))) for name, spec in PARAM_SPECS.items()
               if spec.kind is not float]
    if inputs.latched_error is not None:
        level, message = (Level.ERROR,
                          f'recovered from a non-finite state: {inputs.latched_error}')
    elif clock == CLOCK_EXTERNAL and inputs.clock_silence > CLOCK_SILENCE:
        level, message = Level.WARN, (
            'use_sim_time: no /clock received yet, the node clock stands at 0'
            if math.isinf(inputs.clock_silence) else
            f'use_sim_time: no /clock for {inputs.clock_silence:.1f} s, the node clock '
            'stands still')
    elif inputs.faults:
        level, message = Level.WARN, 'faults injected: ' + ', '.join(inputs.faults)
    elif inputs.watchdog_tripped:
        level, message = Level.WARN, 'watchdog: no valve command, valves closed'
    elif stats.dropped > mark.dropped:
        level, message = Level.WARN, (f'fell behind the clock: dropped '
                                      f'{stats.dropped - mark.dropped:.3f} s')
    elif (config.publish_clock and not config.lockstep and config.real_time_factor > 0.0
          and achieved < SLOW_FACTOR * config.real_time_factor):
        level, message = Level.WARN, (f'slower than real_time_factor = '
                                      f'{config.real_time_factor:g}: achieved {achieved:.3f}')
    else:
        level, message = Level.OK, 'running'
    return Diagnostics(level, message, tuple(values))
