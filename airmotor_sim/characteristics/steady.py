"""When a run at constant inputs has settled, and what it settled to.

A catalogue figure is a steady value, so every run of the test stand
(:mod:`airmotor_sim.characteristics.measure`) is judged here: a running rotor by its
mean speed over whole revolutions in two successive windows, a held or stalled rotor by
its torque or its angle; :func:`run_until_settled` repeats the runs that have not
settled with twice the simulated time, all in batches.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass
from typing import Callable, NamedTuple

import numpy as np

from airmotor_sim.offline.batch import Case, run_batch
from airmotor_sim.offline.simulate import SimulationResult, SolverConfig

#: Status of a measured run: running steadily, stalled (or held), not settled.
RUNNING, STALLED, UNSETTLED = 'running', 'stalled', 'unsettled'

#: Progress callback: (runs done, runs planned so far).
Progress = Callable[[int, int], None]


@dataclass(frozen=True)
class Settling:
    """When a simulated operating point counts as steady.

    Attributes
    ----------
    tolerance : float
        Largest relative difference between the mean speeds of the last two windows.
    window : float
        Shortest averaging window in s; a window is a whole number of revolutions.
    first_duration : float
        Simulated time of the free-speed run from rest in s (doubled until settled).
    longest_duration : float
        Longest simulated time of a run in s; a point not settled by then is reported
        as unsettled.
    held_duration : float
        Simulated time of a held-rotor run in s (doubled until the torque has settled).
    """

    tolerance: float = 1e-3
    window: float = 0.1
    first_duration: float = 1.0
    longest_duration: float = 64.0
    held_duration: float = 0.1


def _crossing_time(t: np.ndarray, phi: np.ndarray, level: float) -> float:
    """Return the time of the last upward crossing of phi = level (linear interpolation)."""
    below = np.flatnonzero(phi < level)
    i = int(below[-1])
    return float(t[i] + (level - phi[i]) / (phi[i + 1] - phi[i]) * (t[i + 1] - t[i]))


class SteadyState(NamedTuple):
    """What :func:`steady_state` finds in a run (speed rad/s, flow kg/s, pressures Pa)."""

    status: str
    speed: float
    air_consumption: float
    p_a: float
    p_b: float
    revolutions: int


class HeldState(NamedTuple):
    """The end of a held-rotor run: STALLED (settled) or UNSETTLED, the static torque in
    N m, the supply flow in kg/s, the chamber pressures in Pa."""

    status: str
    torque: float
    air_consumption: float
    p_a: float
    p_b: float


def steady_state(result: SimulationResult, settling: Settling) -> SteadyState:
    """Detect the steady state of a run and measure it.

    Parameters
    ----------
    result : SimulationResult
        A run with constant inputs.
    settling : Settling
        The tolerance and the shortest window.

    Returns
    -------
    SteadyState
        The status, the mean speed, supply flow and chamber pressures, the revolutions
        in the window. Stalled: over the last half of the run the rotor
        stays within one vane pitch, at rest or rocking about an angle (the Stribeck
        friction's fall with speed can keep it rocking against the chambers' gas spring);
        speed 0, flow and pressures over the last quarter. Running: the mean speed over
        the last n whole revolutions, n the fewest that span ``settling.window``, differs
        from the mean over the n revolutions before by at most the tolerance. Otherwise
        unsettled, with the last window's figures (NaN if not even one revolution).
    """
    t, phi = result['t'], result['phi']
    supplied = result['m_supplied']
    tail = t >= 0.75 * t[-1]
    if np.ptp(phi[t >= 0.5 * t[-1]]) < 2.0 * math.pi / result.params.vanes:
        span = t[-1] - t[tail][0]
        air = (supplied[-1] - supplied[tail][0]) / span if span > 0.0 else 0.0
        return SteadyState(STALLED, 0.0, float(air), float(np.mean(result['p_a'][tail])),
                           float(np.mean(result['p_b'][tail])), 0)
    revolution = 2.0 * math.pi
    available = math.floor((phi[-1] - np.min(phi)) / revolution)
    if available < 1:
        return SteadyState(UNSETTLED, math.nan, math.nan, math.nan, math.nan, 0)
    t_end = float(t[-1])
    last = t_end - _crossing_time(t, phi, phi[-1] - revolution)
    count = max(1, math.ceil(settling.window / last))
    status = UNSETTLED
    if available >= 2 * count:
        start = _crossing_time(t, phi, phi[-1] - count * revolution)
        before = _crossing_time(t, phi, phi[-1] - 2 * count * revolution)
        speed = count * revolution / (t_end - start)
        speed_before = count * revolution / (start - before)
        if abs(speed - speed_before) <= settling.tolerance * abs(speed):
            status = RUNNING
    else:
        count = available
        start = _crossing_time(t, phi, phi[-1] - count * revolution)
        speed = count * revolution / (t_end - start)
    air = (supplied[-1] - np.interp(start, t, supplied)) / (t_end - start)
    window = t >= start
    return SteadyState(status, float(speed), float(air),
                       float(np.mean(result['p_a'][window])),
                       float(np.mean(result['p_b'][window])), count)


def held_state(result: SimulationResult, settling: Settling) -> HeldState:
    """Return the end of a held-rotor run: settled if the torque changed by at most the
    tolerance over the last quarter of the run."""
    t, torque, supplied = result['t'], result['torque'], result['m_supplied']
    i = int(np.searchsorted(t, 0.75 * t[-1]))
    settled = abs(torque[-1] - torque[i]) <= settling.tolerance * abs(torque[-1])
    air = (supplied[-1] - supplied[i]) / (t[-1] - t[i])
    return HeldState(STALLED if settled else UNSETTLED, float(torque[-1]), float(air),
                     float(result['p_a'][-1]), float(result['p_b'][-1]))


class RunCounter:
    """Counts finished runs against planned ones and reports both (thread-safe)."""

    def __init__(self, progress: Progress | None) -> None:
        self.progress = progress
        self.done = 0
        self.planned = 0
        self.lock = threading.Lock()

    def plan(self, count: int) -> None:
        with self.lock:
            self.planned += count

    def __call__(self) -> None:
        with self.lock:
            self.done += 1
            done, planned = self.done, self.planned
        if self.progress is not None:
            self.progress(done, planned)


def run_until_settled(cases: list[Case], durations: list[float],
                       measure: Callable[[SimulationResult], SteadyState | HeldState],
                       settling: Settling, solver: SolverConfig, workers: int | None,
                       counter: RunCounter) -> list[tuple[SteadyState | HeldState, float]]:
    """Run every case; repeat the unsettled ones with twice the time, up to the longest.

    Returns (measurement, simulated duration) per case.
    """
    results: list = [None] * len(cases)
    durations = list(durations)
    pending = list(range(len(cases)))
    while pending:
        counter.plan(len(pending))
        measured = run_batch([cases[i] for i in pending], [durations[i] for i in pending],
                             solver, workers, summary=measure, progress=counter)
        retry = []
        for i, measurement in zip(pending, measured):
            results[i] = (measurement, durations[i])
            if measurement.status == UNSETTLED and \
                    2.0 * durations[i] <= settling.longest_duration:
                durations[i] *= 2.0
                retry.append(i)
        pending = retry
    return results


