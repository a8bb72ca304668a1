"""Calibration of the model from a recording of a motor (docs/characteristics.md,
"Calibrating from a recording").

A datasheet gives a few figures at full opening; a recording of the motor on a bench
(valve commands, load torque if any, joint_states, chamber pressures where recorded)
gives its response at every opening and load it went through. :func:`identify` replays
the recorded inputs through the model and adjusts the parameters that set the response
(:data:`UNKNOWNS`) until the replay matches the recording, by least squares
(:func:`scipy.optimize.least_squares`, trust region within bounds):

- The inputs go through motor_node's own command stage
  (:class:`~airmotor_sim.driver.command.CommandStage`: commands clamped to the stroke,
  the valve watchdog of the base's ``command_timeout``), so the model sees what the node
  integrated; the replay is the offline simulator's integrator
  (:class:`~airmotor_sim.offline.simulate.SolverConfig`) on the physics period's grid
  (1 ms: an input acts from the period it arrives in), segment by segment.
- The residuals are the recorded speed and, where recorded, both chamber pressures
  minus the replay's, each as a mean over whole vane pitches of the replay around each
  recorded sample (:meth:`Replay.half_widths`: a recording at 100 Hz aliases the ripple,
  whose phase varies with every parameter and would make the sum of squares rough), on
  the samples' header stamps where plausible (:func:`_described`), with the speed from
  the recorded angle where recorded; each output divided by its scale (the recorded
  speed range; the supply minus the exhaust pressure).
- While both valves are closed the trapped pressures are compared as changes from
  :data:`TRAPPED_SETTLE` after closing (their level depends on where the rotor stopped,
  their change on leakage only).
- Sensor and transport delays shift every output against the inputs: one delay, the
  time by which the recording lags the model, is fitted with the parameters (the
  outputs are compared at ``t - delay``).
- Not every parameter shows in every recording: friction needs several steady speeds,
  the split between the two valves needs the pressures, leakage a rotor that is slow
  or held, inertia the transients. The primary parameters (:attr:`Unknown.primary`) are
  fitted first, then all from there. After each fit the standard error of every
  parameter follows from the Jacobian of the residuals (s^2 (J^T J)^-1, s^2 the
  residuals' variance times the factor of their correlation,
  :func:`_correlation_factor`); the parameter with the largest relative uncertainty
  beyond :data:`RELATIVE_LIMIT` is set back to its base value and the fit repeated with
  the others, until every fitted parameter is within it. Those put back are reported as
  not identified by the recording. Variables are log factors of the base value (a
  parameter of base value 0, such as a leakage, is linear in its :attr:`Unknown.scale`).

The rest of the parameters (geometry, supply, gas) stay as the base has them: the
recording does not tell them apart from those fitted (a bore and a port width trade
against each other at every operating point), and the bench knows them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy.optimize import least_squares

from airmotor_sim.config_schema import ParameterError
from airmotor_sim.driver.command import CommandSettings, CommandStage, Input
from airmotor_sim.driver.events import EventLog
from airmotor_sim.interfaces import (
    JOINT_STATES,
    LOAD_TORQUE,
    TOPIC_TYPES,
    VALVE_A_COMMAND,
    VALVE_B_COMMAND,
)
from airmotor_sim.offline.simulate import SolverConfig
from airmotor_sim.physics.integrators import NonFiniteStateError
from airmotor_sim.physics.model import AirMotorModel, ValveCommand
from airmotor_sim.physics.params import PARAM_SPECS, MotorParams
from airmotor_sim.recording.runs import Run, Series

#: The grid of the replay in s: motor_node's physics period at its default rate, on
#: which an input acts from the period it arrives in.
REPLAY_INTERVAL = 1e-3
#: Recording and replay are compared as means over whole vane pitches of the replay
#: (free of the ripple, which a recording at the usual 100 Hz aliases) lasting at least
#: this long, so that the recording's mean spans several samples, in s.
SHORTEST_WINDOW = 0.03
#: Time after both valves closed from which the rotor is taken to be at rest and the
#: trapped pressures to change by leakage only, in s.
TRAPPED_SETTLE = 0.2
#: Longest window of whole pitches, in s; a slower rotor (one at rest) is compared over
#: SHORTEST_WINDOW: its ripple is slow enough for the recording to follow it.
LONGEST_WINDOW = 0.1
#: A fitted parameter's standard error may be at most this fraction of its value (of
#: its scale, for a value below the scale); beyond it the recording does not identify it.
RELATIVE_LIMIT = 0.2
#: Largest factor by which a fitted parameter may differ from its base value.
MAX_FACTOR = 20.0
#: Bounds of the fitted delay in s (a negative one: the recorder's clock runs behind).
DELAY_BOUNDS = (-0.05, 0.2)
#: Most residual evaluations of one fit (each Jacobian costs one per variable).
MAX_EVALUATIONS = 1500
#: Step of the forward differences of the Jacobian, in the units of the variables: wide
#: enough to step over the small roughness of the residuals (a rotor that stopped starts
#: again at an angle that varies with every parameter).
DIFFERENCE_STEP = 0.05
#: Start of a variable fitted linearly from a base value of 0, in its scale: inside the
#: bounds, since least_squares' first trust region is as large as the start vector.
LINEAR_START = 0.1
#: Delays tried for the start of the fit, in s: the one that matches the base's replay
#: best is where the fit starts.
DELAY_STEP = 1e-3
#: Residual of every sample where the replay fails (a parameter set the model cannot
#: integrate): worse than any replay that runs.
FAILED_RESIDUAL = 10.0


class RecordingError(ValueError):
    """A recording without what the calibration needs (the message names the topic)."""


@dataclass(frozen=True)
class Unknown:
    """A parameter the recording may identify.

    Attributes
    ----------
    name : str
        The parameter (:data:`~airmotor_sim.physics.params.PARAM_SPECS`).
    scale : float
        Its unit of variation when its base value is 0 (then it is fitted linearly, from
        0 up); otherwise it is fitted as a log factor of the base value.
    excited_by : str
        What in a recording shows it, for the report and the docs.
    flow_model : str
        The flow law it belongs to ('' for both).
    primary : bool
        Fitted first, alone: the parameters that set the response at every operating
        point. The others then start from that fit, so that they enter where they improve
        it rather than make up for a primary one at its base value (a dead band and
        leakage taking the place of a narrower valve port).
    """

    name: str
    scale: float
    excited_by: str
    flow_model: str = ''
    primary: bool = False


#: The parameters a recording may identify, in the report's order.
UNKNOWNS = (
    Unknown('inertia', 1e-4, 'the speed transients after each step', primary=True),
    Unknown('viscous_friction', 1e-3, 'steady speeds at several openings and loads',
            primary=True),
    Unknown('stiction_torque', 0.05, 'the rotor starting and stopping at small openings'),
    Unknown('coulomb_ratio', 0.1, 'steady speeds at low and high speed, load steps'),
    Unknown('vane_friction', 1e-6, 'steady speeds at high speed'),
    Unknown('port_width_a', 1e-4, 'steady speeds and chamber pressures at several '
            'openings', 'paper', primary=True),
    Unknown('port_width_b', 1e-4, 'steady speeds and chamber pressures at several '
            'openings', 'paper', primary=True),
    Unknown('sonic_conductance_a', 1e-9, 'steady speeds and chamber pressures at several '
            'openings', 'iso6358', primary=True),
    Unknown('sonic_conductance_b', 1e-9, 'steady speeds and chamber pressures at several '
            'openings', 'iso6358', primary=True),
    Unknown('valve_dead_band', 5e-5, 'small openings, near where the rotor starts'),
    Unknown('internal_leakage', 1e-9, 'chamber pressures with the rotor slow or held'),
    Unknown('external_leakage', 1e-10, 'chamber pressures with both valves closed'),
)


@dataclass(frozen=True)
class Recording:
    """What the fit uses of a recorded run: the inputs as segments and the outputs.

    Attributes
    ----------
    source : str
        What was read.
    start, end : float
        The span replayed in s (the run's time axis), from the first to the last
        recorded speed.
    changes : tuple of (float, ValveCommand)
        The inputs in force from each time on, in time order; the first at ``start``.
    speed : Series
        Rotor speed in rad/s.
    pressure_a, pressure_b : Series or None
        Chamber pressures in Pa (absolute), where recorded.
    position : Series or None
        Rotor angle in rad (unwrapped), where recorded with the speed: the mean speed
        over a window is then its change of angle, free of the lag of a velocity that
        an encoder's driver computes over its publish period.
    recorded : tuple of str
        The input topics found (valve commands, load torque).
    """

    source: str
    start: float
    end: float
    changes: tuple[tuple[float, ValveCommand], ...]
    speed: Series
    pressure_a: Series | None = None
    pressure_b: Series | None = None
    position: Series | None = None
    recorded: tuple[str, ...] = ()

    @property
    def outputs(self) -> dict[str, Series]:
        """The recorded outputs the fit compares, by name ('speed', 'p_a', 'p_b')."""
        found = {'speed': self.speed, 'p_a': self.pressure_a, 'p_b': self.pressure_b}
        return {name: series for name, series in found.items() if series is not None}


def _missing(run: Run, what: str, topics: tuple[str, ...], why: str) -> RecordingError:
    held = ', '.join(sorted(run.topic_times)) or 'no topic'
    names = ' or '.join(f'{topic} ({TOPIC_TYPES[topic]})' for topic in topics)
    return RecordingError(f'{run.source} has no {what}: no {names} message; the '
                          f'calibration needs it for {why} (the bag holds {held})')


#: Largest median age of a recorded message (receive time minus header stamp) at which
#: its stamp is taken as the time it describes, in s; beyond it (or below 0) the stamps
#: are of another clock (or not set) and the receive times are used.
STAMP_AGE_LIMIT = 1.0


def _described(run: Run, name: str, stamps: str) -> Series | None:
    """Return series ``name`` of the run on the time axis of its header stamps (the time
    each sample describes, free of the recorder's receive jitter), where the bag holds
    plausible ones; else on its receive times. None if the run has no such series."""
    series, stamped = run.series.get(name), run.series.get(stamps)
    if series is None or stamped is None or len(stamped.t) != len(series.t):
        return series
    age = float(np.median(stamped.t - stamped.values)) if len(series.t) else -1.0
    order = np.argsort(stamped.values, kind='stable')
    if not 0.0 <= age <= STAMP_AGE_LIMIT:
        return series
    return Series(stamped.values[order], series.values[order])


def recording_from_run(run: Run, base: MotorParams, command_timeout: float) -> Recording:
    """Return the inputs and outputs of a recorded run for :func:`identify`.

    Parameters
    ----------
    run : Run
        A run loaded from a bag (:func:`~airmotor_sim.recording.runs.load_run`).
    base : MotorParams
        The base motor (its stroke clamps the commands).
    command_timeout : float
        motor_node's valve watchdog in s (0: off), applied to the recorded commands as
        the node applied it.

    Returns
    -------
    Recording

    Raises
    ------
    RecordingError
        If the run has no rotor speed (joint_states with velocities) or no valve command
        (at least one of the two topics), naming the topic.
    """
    speed = _described(run, 'speed', 'joint_stamp')
    if speed is None or len(speed.values) < 10:
        raise _missing(run, 'rotor speed', (JOINT_STATES,),
                       'the speed to fit (at least 10 joint_states with a velocity)')
    valves = {Input.VALVE_A: run.series.get('valve_a'), Input.VALVE_B: run.series.get('valve_b')}
    if all(series is None or not len(series.values) for series in valves.values()):
        raise _missing(run, 'valve command', (VALVE_A_COMMAND, VALVE_B_COMMAND),
                       'the inputs to replay')
    inputs = {**valves, Input.LOAD_TORQUE: run.series.get('load_torque')}
    events = sorted((float(t), index, which, float(value))
                    for index, (which, series) in enumerate(inputs.items())
                    if series is not None for t, value in zip(series.t, series.values))
    stage = CommandStage(CommandSettings(command_timeout, 0.0, False,
                                         base.max_spool_displacement),
                         {which: which.value for which in Input}, EventLog())
    start, end = float(speed.t[0]), float(speed.t[-1])
    changes: list[tuple[float, ValveCommand]] = [(start, stage.command)]

    def keep(t: float) -> None:
        command = stage.command
        if command != changes[-1][1]:
            changes.append((max(t, start), command))
    for t, _, which, value in events:
        deadline = stage.watchdog_deadline_ns()
        if deadline is not None and deadline < round(t * 1e9):
            stage.run_watchdog(deadline + 1)
            keep(deadline * 1e-9)
        stage.receive(which, value, round(t * 1e9))
        keep(t)
    # A command before the first speed sample is the one in force at the start.
    in_force = [change for change in changes if change[0] <= start]
    changes = [(start, in_force[-1][1])] + [c for c in changes if c[0] > start]
    recorded = tuple(topic for topic, name in ((VALVE_A_COMMAND, 'valve_a'),
                                               (VALVE_B_COMMAND, 'valve_b'),
                                               (LOAD_TORQUE, 'load_torque'))
                     if name in run.series)
    pressures = [_described(run, name, f'{name}_stamp') for name in ('p_a', 'p_b')]
    pressures = [s if s is not None and len(s.values) >= 10 else None for s in pressures]
    position = _described(run, 'position', 'joint_stamp')
    if position is None or len(position.t) != len(speed.t):
        position = None
    return Recording(run.source, start, end, tuple(changes), speed, *pressures, position,
                     recorded)


def _running_integral(t: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Return the integral of the piecewise-linear ``values`` from ``t[0]`` to each ``t``."""
    steps = np.diff(t) * (values[1:] + values[:-1]) / 2
    return np.concatenate(([0.0], np.cumsum(steps)))


def window_means(t: np.ndarray, values: np.ndarray, centres: np.ndarray,
                 half_widths: np.ndarray) -> np.ndarray:
    """Return the means of the piecewise-linear ``values`` over ``centres`` +- ``half_widths``.

    Parameters
    ----------
    t, values : numpy.ndarray
        Samples, ``t`` increasing; held constant beyond both ends.
    centres, half_widths : numpy.ndarray
        The windows (``half_widths`` > 0), in s.
    """
    total = _running_integral(t, values)
    lo, hi = centres - half_widths, centres + half_widths

    def integral(at: np.ndarray) -> np.ndarray:
        inside = np.interp(at, t, total)
        return inside + (np.clip(at - t[-1], 0.0, None) * values[-1]
                         + np.clip(at - t[0], None, 0.0) * values[0])
    return (integral(hi) - integral(lo)) / (hi - lo)


@dataclass(frozen=True)
class Replay:
    """The model's response to a recording's inputs, on the replay grid.

    Attributes
    ----------
    t : numpy.ndarray
        Times in s on the recording's axis.
    outputs : dict[str, numpy.ndarray]
        'speed' (rad/s), 'p_a', 'p_b' (Pa) at ``t``.
    pitch : float
        The vane pitch 2 pi / N in rad: the period of the ripple over the angle.
    """

    t: np.ndarray
    outputs: dict[str, np.ndarray]
    pitch: float

    def half_widths(self, t: np.ndarray) -> np.ndarray:
        """Half the averaging window around each ``t`` (model time): the time the rotor
        takes for the fewest whole vane pitches that last :data:`SHORTEST_WINDOW`, at
        most :data:`LONGEST_WINDOW` (a slow rotor, one at rest)."""
        speed = np.abs(np.interp(t, self.t, self.outputs['speed']))
        pitch_time = self.pitch / np.maximum(speed, 1e-9)
        window = np.ceil(SHORTEST_WINDOW / pitch_time) * pitch_time
        return np.where(window > LONGEST_WINDOW, SHORTEST_WINDOW, window) / 2

    def means(self, name: str, t: np.ndarray, half_widths: np.ndarray) -> np.ndarray:
        """Return output ``name`` averaged over the windows ``t`` +- ``half_widths``."""
        return window_means(self.t, self.outputs[name], t, half_widths)


def _start_params(params: MotorParams, recording: Recording) -> MotorParams:
    """Return ``params`` with the initial state of the recording's first samples."""
    def first(series: Series | None, name: str) -> dict[str, float]:
        if series is None:
            return {}
        spec = PARAM_SPECS[name]
        return {name: float(np.clip(series.values[0], spec.low, spec.high))}
    return params.replace(**first(recording.speed, 'initial_velocity'),
                          **first(recording.pressure_a, 'initial_pressure_a'),
                          **first(recording.pressure_b, 'initial_pressure_b'))


def replay(params: MotorParams, recording: Recording,
           solver: SolverConfig = SolverConfig()) -> Replay:
    """Run the model through the recorded inputs, from the recording's first state.

    The initial speed and pressures are the first recorded ones (where recorded); each
    input change acts from the replay grid's period it falls in.

    Parameters
    ----------
    params : MotorParams
        The motor.
    recording : Recording
        The inputs and the span.
    solver : SolverConfig
        The integrator (the offline default); its sample interval is replaced by
        :data:`REPLAY_INTERVAL`.

    Returns
    -------
    Replay

    Raises
    ------
    NonFiniteStateError
        If the model cannot be integrated with these parameters.
    """
    model = AirMotorModel(_start_params(params, recording))
    integrator = solver.integrator(model)
    state = model.initial_state(recording.start)
    ticks = [round((t - recording.start) / REPLAY_INTERVAL) for t, _ in recording.changes]
    last = max(round((recording.end - recording.start) / REPLAY_INTERVAL), 1)
    ticks = [min(tick, last) for tick in ticks] + [last]
    blocks = []
    for (_, command), begin, stop in zip(recording.changes, ticks, ticks[1:]):
        if stop <= begin:
            continue
        rows, state = integrator.sample(state, command, REPLAY_INTERVAL, stop - begin)
        blocks.append(rows[:-1])      # each segment's end is the next one's start
    blocks.append(rows[-1:])
    rows = np.concatenate(blocks)
    t = recording.start + np.arange(len(rows)) * REPLAY_INTERVAL
    return Replay(t, {'speed': rows[:, 2], 'p_a': rows[:, 3], 'p_b': rows[:, 4]},
                  2.0 * math.pi / params.vanes)


@dataclass(frozen=True)
class Estimate:
    """A parameter after the fit.

    Attributes
    ----------
    name : str
        The parameter.
    base, value : float
        Its base value and the calibrated one (the base's where not identified).
    std_error : float
        Standard error of the fitted value in the parameter's unit (NaN if not fitted).
    identified : bool
        True if fitted, within :data:`RELATIVE_LIMIT`.
    relative_error : float
        ``std_error`` over the value (over the scale for a value below it); for one
        not identified, the uncertainty it had when it was set back.
    """

    name: str
    base: float
    value: float
    std_error: float
    identified: bool
    relative_error: float


@dataclass
class Identification:
    """The result of :func:`identify`.

    Attributes
    ----------
    params : MotorParams
        The calibrated motor: the base with the identified parameters.
    base : MotorParams
        The base motor.
    estimates : list of Estimate
        Every unknown of :data:`UNKNOWNS` that applies to the base's flow law.
    delay, delay_error : float
        The fitted lag of the recorded outputs behind the model, and its standard error,
        in s.
    rms_base, rms_fitted : dict[str, float]
        RMS difference between recording and replay per output ('speed' rad/s, 'p_a',
        'p_b' Pa), with the base (and the fitted delay) and with the calibrated motor.
    evaluations : int
        Replays run.
    fitted, base_replay : Replay
        The replays of the calibrated and the base motor, for the figure.
    """

    params: MotorParams
    base: MotorParams
    estimates: list[Estimate]
    delay: float
    delay_error: float
    rms_base: dict[str, float]
    rms_fitted: dict[str, float]
    evaluations: int
    fitted: Replay
    base_replay: Replay


def _closed_spans(recording: Recording, base: MotorParams) -> list[tuple[float, float]]:
    """Return the spans (start, end) in s over which both valves are closed."""
    ends = [t for t, _ in recording.changes[1:]] + [recording.end]
    return [(t, end) for (t, c), end in zip(recording.changes, ends)
            if max(abs(c.valve_a), abs(c.valve_b)) <= base.valve_dead_band]


def _compared(recording: Recording, name: str, base: MotorParams
              ) -> tuple[np.ndarray, list[tuple[float, np.ndarray]]]:
    """Return which samples of output ``name`` the fit compares as they are, and those it
    compares as changes from a reference time.

    Every speed is compared as it is, the pressures but where both valves are closed:
    the air trapped in a chamber then has a pressure set by the angle the rotor stopped
    at, which no parameter predicts. From :data:`TRAPPED_SETTLE` after the valves closed
    the rotor is at rest and the trapped pressures change by leakage only: those samples
    are compared as changes from that time (one reference time per closed span).
    """
    t = recording.outputs[name].t
    kept = np.ones(len(t), dtype=bool)
    changes = []
    if name == 'speed':
        return kept, changes
    for start, end in _closed_spans(recording, base):
        kept &= ~((t >= start) & (t < end))
        reference = start + TRAPPED_SETTLE
        later = np.flatnonzero((t > reference) & (t < end))
        if len(later):
            changes.append((reference, later))
    return kept, changes


class _Problem:
    """The least-squares problem over a subset of the unknowns and the delay."""

    def __init__(self, recording: Recording, base: MotorParams,
                 unknowns: list[Unknown], solver: SolverConfig) -> None:
        self.recording, self.base, self.unknowns, self.solver = (recording, base,
                                                                 unknowns, solver)
        self.evaluations = 0
        self._cache: tuple[tuple | None, Replay | None] = (None, None)
        speed = recording.speed.values
        self.scales = {'speed': max(float(np.ptp(speed)), 1.0),
                       'p_a': base.supply_pressure - base.exhaust_pressure,
                       'p_b': base.supply_pressure - base.exhaust_pressure}
        compared = {name: _compared(recording, name, base) for name in recording.outputs}
        self.kept = {name: kept for name, (kept, _) in compared.items()}
        self.trapped = {name: changes for name, (_, changes) in compared.items()}
        #: Residuals per output, in the order of :meth:`residuals`.
        self.counts = {name: int(np.count_nonzero(kept)) + sum(len(i) for _, i in changes)
                       for name, (kept, changes) in compared.items()}
        self.size = sum(self.counts.values())

    def is_linear(self, unknown: Unknown) -> bool:
        """True if ``unknown`` is fitted linearly (its base value is 0)."""
        return getattr(self.base, unknown.name) == 0.0

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of the variables: the parameters' then the delay (in ms)."""
        low, high = [], []
        for unknown in self.unknowns:
            spec, value = PARAM_SPECS[unknown.name], getattr(self.base, unknown.name)
            if self.is_linear(unknown):
                low.append(0.0)
                high.append(min(spec.high, MAX_FACTOR * unknown.scale) / unknown.scale)
            else:
                floor = spec.low if spec.low > 0.0 else value / MAX_FACTOR
                low.append(math.log(max(floor, value / MAX_FACTOR) / value))
                high.append(math.log(min(spec.high, value * MAX_FACTOR) / value))
        return (np.array(low + [DELAY_BOUNDS[0] * 1e3]),
                np.array(high + [DELAY_BOUNDS[1] * 1e3]))

    def values(self, x: np.ndarray) -> dict[str, float]:
        """The parameter values at the variables ``x``."""
        return {u.name: (u.scale * float(v) if self.is_linear(u)
                         else getattr(self.base, u.name) * math.exp(float(v)))
                for u, v in zip(self.unknowns, x)}

    def params_at(self, x: np.ndarray) -> MotorParams:
        """The motor at the variables ``x``."""
        return self.base.replace(**self.values(x))

    def replay_at(self, x: np.ndarray) -> Replay | None:
        """The replay of the motor at ``x`` (None if it cannot be integrated); the last
        one is kept, so a step of the delay alone replays nothing."""
        key = tuple(float(v) for v in x[:-1])
        if key != self._cache[0]:
            self.evaluations += 1
            try:
                result = replay(self.params_at(x), self.recording, self.solver)
            except (NonFiniteStateError, ParameterError):
                result = None
            self._cache = (key, result)
        return self._cache[1]

    def differences(self, result: Replay, delay: float) -> dict[str, np.ndarray]:
        """Recorded minus replayed output, per output, in its unit, both averaged over
        a vane pitch of the replay around each recorded sample."""
        found = {}
        position = self.recording.position
        for name, series in self.recording.outputs.items():
            t = series.t[self.kept[name]]
            h = result.half_widths(t - delay)
            if name == 'speed' and position is not None:
                recorded = (np.interp(t + h, position.t, position.values)
                            - np.interp(t - h, position.t, position.values)) / (2 * h)
            else:
                recorded = window_means(series.t, series.values, t, h)
            parts = [recorded - result.means(name, t - delay, h)]
            for reference, indices in self.trapped[name]:
                at = np.concatenate(([reference], series.t[indices]))
                h = np.full(len(at), SHORTEST_WINDOW / 2)
                change = (window_means(series.t, series.values, at, h)
                          - result.means(name, at - delay, h))
                parts.append(change[1:] - change[0])
            found[name] = np.concatenate(parts)
        return found

    def residuals(self, x: np.ndarray) -> np.ndarray:
        """The scaled differences of every output, in one vector."""
        result = self.replay_at(x)
        if result is None:
            return np.full(self.size, FAILED_RESIDUAL)
        return np.concatenate([d / self.scales[name] for name, d in
                               self.differences(result, x[-1] * 1e-3).items()])

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """Forward differences of :meth:`residuals`, one replay per parameter."""
        r0 = self.residuals(x)
        low, high = self.bounds()
        columns = []
        for i in range(len(x)):
            step = DIFFERENCE_STEP if x[i] + DIFFERENCE_STEP <= high[i] else -DIFFERENCE_STEP
            xi = x.copy()
            xi[i] += step
            columns.append((self.residuals(xi) - r0) / step)
        return np.column_stack(columns)


def _correlation_factor(problem: _Problem, r: np.ndarray) -> float:
    """Return by how much correlated residuals inflate the variance of the estimates.

    Neighbouring residuals are not independent (the windows overlap, the model's error
    is smooth): with a lag-one correlation rho, n samples carry the information of about
    n (1 - rho) / (1 + rho) independent ones. The factor (1 + rho) / (1 - rho) of each
    output is weighted by its share of the sum of squares.
    """
    total, weighted, start = float(r @ r), 0.0, 0
    for count in problem.counts.values():
        part = r[start:start + count]
        start += len(part)
        if len(part) < 3 or not np.any(part):
            continue
        rho = float(np.clip(np.corrcoef(part[:-1], part[1:])[0, 1], 0.0, 0.99))
        weighted += float(part @ part) * (1 + rho) / (1 - rho)
    return weighted / total if total > 0.0 else 1.0


#: Singular values of the column-normalised Jacobian below this have no information:
#: the combinations of variables along them are not determined.
SINGULAR_LIMIT = 1e-8


def _unscaled_variances(jac: np.ndarray) -> np.ndarray:
    """Return the diagonal of (J^T J)^-1, infinite for a variable the residuals do not
    determine (a zero column, or one in a combination along a vanishing singular value).

    The columns are normalised first, so that a column that is merely small (a parameter
    with a weak effect) is not mistaken for a missing one.
    """
    norms = np.linalg.norm(jac, axis=0)
    variances = np.full(jac.shape[1], math.inf)
    live = norms > 0.0
    if not np.any(live):
        return variances
    _, singular, vt = np.linalg.svd(jac[:, live] / norms[live], full_matrices=False)
    weights = vt ** 2
    determined = singular > SINGULAR_LIMIT * singular[0]
    inside = (weights[~determined] > 1e-12).any(axis=0)
    scaled = (weights[determined] / singular[determined, None] ** 2).sum(axis=0)
    variances[live] = np.where(inside, math.inf, scaled) / norms[live] ** 2
    return variances


def _uncertainty(problem: _Problem, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return the standard errors of the variables and the relative error of each
    parameter (last: the delay's standard error in ms, not relative)."""
    r = problem.residuals(x)
    jac = problem.jacobian(x)
    dof = max(len(r) - len(x), 1)
    variance = float(r @ r) / dof * _correlation_factor(problem, r)
    errors = np.sqrt(_unscaled_variances(jac) * variance)
    relative = errors.copy()
    for i, unknown in enumerate(problem.unknowns):
        if problem.is_linear(unknown):
            relative[i] = errors[i] / max(x[i], 1.0)
    return errors, relative


def _best_delay(problem: _Problem) -> float:
    """Return the delay in ms on the grid of :data:`DELAY_STEP` with which the base's
    replay matches the recording best."""
    # Whole ms: least_squares' first trust region is as large as the start vector, which
    # a delay of 1e-14 ms (of the floating-point grid) with every factor at 1 would shrink.
    grid = np.round(np.arange(DELAY_BOUNDS[0], DELAY_BOUNDS[1] + DELAY_STEP / 2,
                              DELAY_STEP) * 1e3)
    costs = [float(np.sum(problem.residuals(np.array([d])) ** 2)) for d in grid]
    return float(grid[int(np.argmin(costs))])


def _rms(problem: _Problem, result: Replay, delay: float) -> dict[str, float]:
    return {name: float(np.sqrt(np.mean(d ** 2)))
            for name, d in problem.differences(result, delay).items()}


def _fit(problem: _Problem, x0: np.ndarray):
    """Return scipy's least-squares result for ``problem`` from ``x0``."""
    low, high = problem.bounds()
    return least_squares(problem.residuals, np.clip(x0, low, high), jac=problem.jacobian,
                         bounds=(low, high), x_scale=1.0, method='trf',
                         max_nfev=MAX_EVALUATIONS // (len(problem.unknowns) + 2),
                         xtol=1e-4, ftol=1e-6)


def identify(recording: Recording, base: MotorParams,
             solver: SolverConfig = SolverConfig(),
             progress: Callable[[str], None] | None = None) -> Identification:
    """Fit the parameters the recording identifies; keep the rest from the base.

    Parameters
    ----------
    recording : Recording
        Inputs and outputs (:func:`recording_from_run`).
    base : MotorParams
        The motor to start from; what the recording does not identify stays as it is.
    solver : SolverConfig
        The replay's integrator (the offline default).
    progress : callable, optional
        Called with one line per fit round.

    Returns
    -------
    Identification
    """
    unknowns = [u for u in UNKNOWNS if u.flow_model in ('', base.flow_model)]
    active = list(unknowns)
    dropped: dict[str, float] = {}
    start = {u.name: LINEAR_START if getattr(base, u.name) == 0.0 else 0.0 for u in unknowns}
    x_start = dict(start)
    delay_start = _best_delay(_Problem(recording, base, [], solver))
    evaluations = 1
    primary = [u for u in unknowns if u.primary]
    problem = _Problem(recording, base, primary, solver)
    fit = _fit(problem, np.array([x_start[u.name] for u in primary] + [delay_start]))
    evaluations += problem.evaluations
    x_start.update((u.name, float(v)) for u, v in zip(primary, fit.x))
    delay_start = float(fit.x[-1])
    if progress is not None:
        progress(f'fit of the {len(primary)} primary parameters: cost {fit.cost:.4g}, '
                 f'{problem.evaluations} replays')
    while True:
        problem = _Problem(recording, base, active, solver)
        fit = _fit(problem, np.array([x_start[u.name] for u in active] + [delay_start]))
        errors, relative = _uncertainty(problem, fit.x)
        evaluations += problem.evaluations
        worst = int(np.argmax(relative[:-1])) if active else -1
        if progress is not None:
            progress(f'fit of {len(active)} parameters: cost {fit.cost:.4g}, '
                     f'{problem.evaluations} replays'
                     + (f'; least certain {active[worst].name} '
                        f'({relative[worst]:.0%})' if active else ''))
        if not active or relative[worst] <= RELATIVE_LIMIT:
            break
        x_start.update((u.name, float(v)) for u, v in zip(active, fit.x))
        delay_start = float(fit.x[-1])
        dropped[active[worst].name] = float(relative[worst])
        x_start[active[worst].name] = start[active[worst].name]
        del active[worst]
    values = problem.values(fit.x)
    params = problem.params_at(fit.x)
    estimates = []
    for unknown in unknowns:
        base_value = getattr(base, unknown.name)
        if unknown.name in values:
            i = active.index(unknown)
            value = values[unknown.name]
            error = (errors[i] * unknown.scale if problem.is_linear(unknown)
                     else errors[i] * value)
            estimates.append(Estimate(unknown.name, base_value, value, error, True,
                                      float(relative[i])))
        else:
            estimates.append(Estimate(unknown.name, base_value, base_value, math.nan,
                                      False, dropped[unknown.name]))
    delay = float(fit.x[-1]) * 1e-3
    fitted = problem.replay_at(fit.x)
    base_replay = replay(base, recording, solver)
    evaluations += 1
    return Identification(params, base, estimates, delay, float(errors[-1]) * 1e-3,
                          _rms(problem, base_replay, delay), _rms(problem, fitted, delay),
                          evaluations, fitted, base_replay)
