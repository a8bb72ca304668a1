"""The standard controller benchmark: speed steps, a load step and a supply drop.

A speed controller is run on a motor through motor_node's driver core with its sensor
models (:func:`~airmotor_sim.evaluation.runners.run_driver_loop`), over
:data:`BENCHMARK_SCENARIO`, and each phase (:data:`PHASES`) is measured
(:func:`phase_figures`): rise time, settling time, overshoot, steady error, IAE, ITAE
and the air used. The default motor is the realistic profile
(``config/motor_realistic.yaml``) with the sensors of ``config/sensors_realistic.yaml``;
``python -m airmotor_sim benchmark-controller`` prints the table, ``bench/controller.py``
runs the same scenario over DDS on the installed nodes. docs/sensors.md gives the
figures, with the ideal plant beside them.

Every figure is taken on the true speed averaged over one vane pitch (as the figures of
:mod:`airmotor_sim.evaluation.metrics`: the torque ripple of the vanes is not the
controller's to remove), with the pitch at the phase's setpoint (the previous one for
setpoint 0).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from airmotor_sim.evaluation.metrics import (
    mean_speed,
    pitch_average,
    pitch_time,
    settling_time,
    time_window,
)
from airmotor_sim.evaluation.runners import ClosedLoopResult
from airmotor_sim.evaluation.scenario import LOAD_STEP, Event, Scenario

#: The steps' targets (issue 5's): within SETTLING_BAND in SETTLING_TIME s, at most
#: MAX_OVERSHOOT % of the step beyond the setpoint.
SETTLING_BAND = 0.02
SETTLING_TIME = 0.3
MAX_OVERSHOOT = 10.0
#: Length of the steady-state window at the end of each phase, s.
STEADY_WINDOW = 0.3
#: The supply drop (absolute Pa); the load step is the standard scenario's LOAD_STEP,
#: against the motion at -20 rad/s.
SUPPLY_BEFORE = 600_000.0
SUPPLY_AFTER = 400_000.0


@dataclass(frozen=True)
class Phase:
    """One phase of the benchmark.

    Attributes
    ----------
    name : str
        What happens at its start.
    start, end : float
        Its interval, s.
    previous, setpoint : float
        The setpoint before and during the phase, rad/s (equal for a disturbance).
    """

    name: str
    start: float
    end: float
    previous: float
    setpoint: float

    @property
    def is_step(self) -> bool:
        """True for a setpoint step, False for a disturbance at a constant setpoint."""
        return self.setpoint != self.previous

    @property
    def scale(self) -> float:
        """The size the overshoot is relative to, rad/s: the step, or the setpoint."""
        return abs(self.setpoint - self.previous) if self.is_step else abs(self.setpoint)

    @property
    def reference(self) -> float:
        """The size the band and the steady error are relative to, rad/s: the setpoint,
        or the step for setpoint 0."""
        return abs(self.setpoint) or abs(self.setpoint - self.previous)


#: The phases: 0 -> 40 -> -20 rad/s, a load step of LOAD_STEP against the motion, the
#: supply from 6 to 4 bar (absolute) under that load, then -20 -> 0 rad/s without load.
PHASES = (
    Phase('0 -> 40 rad/s', 0.0, 1.0, 0.0, 40.0),
    Phase('40 -> -20 rad/s', 1.0, 2.0, 40.0, -20.0),
    Phase(f'load {LOAD_STEP:g} N m', 2.0, 2.6, -20.0, -20.0),
    Phase(f'supply {SUPPLY_BEFORE / 1e5:g} -> {SUPPLY_AFTER / 1e5:g} bar', 2.6, 3.4, -20.0,
          -20.0),
    Phase('-20 -> 0 rad/s', 3.4, 4.4, -20.0, 0.0),
)
BENCHMARK_SCENARIO = Scenario(duration=PHASES[-1].end, events=(
    Event(0.0, setpoint=40.0, supply_pressure=SUPPLY_BEFORE),
    Event(1.0, setpoint=-20.0),
    Event(2.0, load_torque=LOAD_STEP),
    Event(2.6, supply_pressure=SUPPLY_AFTER),
    Event(3.4, setpoint=0.0, load_torque=0.0),
))


@dataclass(frozen=True)
class PhaseFigures:
    """The figures of one phase (times from the phase's start).

    Attributes
    ----------
    phase : Phase
        The phase.
    rise_time : float
        10 % to 90 % of a step, s (nan for a disturbance; inf if not reached).
    settling_time : float
        Until the speed stays within SETTLING_BAND of the reference around the setpoint,
        s (inf if it does not within the phase).
    overshoot : float
        Largest excursion beyond the setpoint in the step's direction (a disturbance:
        either way), % of the scale.
    steady_error : float
        Mean speed over the last STEADY_WINDOW s less the setpoint, % of the reference.
    iae, itae : float
        Integral of |error| (rad) and of time times |error| (rad s) over the phase.
    air_used : float
        Air drawn from the supply during the phase, g (nan if not recorded).
    """

    phase: Phase
    rise_time: float
    settling_time: float
    overshoot: float
    steady_error: float
    iae: float
    itae: float
    air_used: float

    @property
    def meets_targets(self) -> bool:
        """For a step: settled in SETTLING_TIME with at most MAX_OVERSHOOT."""
        return self.settling_time <= SETTLING_TIME and self.overshoot <= MAX_OVERSHOOT


def _rise_time(t: np.ndarray, speed: np.ndarray, phase: Phase) -> float:
    progress = (speed - phase.previous) / (phase.setpoint - phase.previous)

    def first(level: float) -> float:
        reached = np.nonzero(progress >= level)[0]
        return t[reached[0]] if len(reached) else math.inf
    return float(first(0.9) - first(0.1))


def phase_figures(result: ClosedLoopResult, phase: Phase) -> PhaseFigures:
    """Measure one phase of a run of :data:`BENCHMARK_SCENARIO`.

    Parameters
    ----------
    result : ClosedLoopResult
        The run (true phi; ``air_supplied`` if recorded).
    phase : Phase
        Which phase.

    Returns
    -------
    PhaseFigures
        The figures.
    """
    window = pitch_time(result.vanes, phase.setpoint or phase.previous)
    speed_all = pitch_average(result.t, result.phi, window)
    mask = time_window(result, phase.start, phase.end)
    t, speed = result.t[mask], speed_all[mask]
    error = speed - phase.setpoint
    if phase.is_step:
        excursion = error * math.copysign(1.0, phase.setpoint - phase.previous)
        rise = _rise_time(t, speed, phase)
    else:
        excursion, rise = np.abs(error), math.nan
    settling = settling_time(t, error, phase.start, SETTLING_BAND * phase.reference)
    steady = mean_speed(result, phase.end - STEADY_WINDOW, phase.end) - phase.setpoint
    elapsed = t - phase.start
    dt = np.diff(t, append=phase.end)
    air = math.nan
    if result.air_supplied is not None:
        supplied = result.air_supplied[mask]
        air = 1e3 * float(supplied[-1] - supplied[0])
    return PhaseFigures(
        phase=phase, rise_time=rise, settling_time=settling,
        overshoot=100.0 * max(0.0, float(np.max(excursion))) / phase.scale,
        steady_error=100.0 * steady / phase.reference,
        iae=float(np.sum(np.abs(error) * dt)), itae=float(np.sum(elapsed * np.abs(error) * dt)),
        air_used=air)


def benchmark_figures(result: ClosedLoopResult,
                      phases: Sequence[Phase] = PHASES) -> list[PhaseFigures]:
    """Return the figures of every phase of a run."""
    return [phase_figures(result, phase) for phase in phases]


#: Columns of :func:`figure_rows` (and of the CSV).
COLUMNS = ('phase', 'rise_s', 'settling_s', 'overshoot_pct', 'steady_error_pct', 'iae_rad',
           'itae_rad_s', 'air_g', 'targets')


def figure_rows(figures: Sequence[PhaseFigures]) -> list[tuple[str, ...]]:
    """Return the figures as table rows of text (see :data:`COLUMNS`)."""
    rows = []
    for f in figures:
        verdict = ('met' if f.meets_targets else 'MISSED') if f.phase.is_step else ''
        rows.append((f.phase.name, f'{f.rise_time:.3f}', f'{f.settling_time:.3f}',
                     f'{f.overshoot:.1f}', f'{f.steady_error:+.2f}', f'{f.iae:.3f}',
                     f'{f.itae:.4f}', f'{f.air_used:.2f}', verdict))
    return rows
