"""Many motors at once: parameter sweeps on the compiled fast path.

The work of one motor is a plain function, :func:`run_case` (a picklable case in, its
summary out), which :func:`stream_batch` maps over the motors on worker threads (the
compiled kernel releases the GIL) and which a process pool or a cluster can map as well.
:func:`stream_batch` keeps only a few cases in flight and hands back each summary, in
order, as soon as it and those before it are done, and :func:`grid_points` makes the
cases of a sweep one at a time; so a sweep (:func:`sweep_rows`, streamed to its CSV)
holds a bounded number of motors in memory however many it runs
(docs/performance.md, bench/batch.py).
"""

from __future__ import annotations

import itertools
import math
import os
from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence

from airmotor_sim.config_schema import ParameterError
from airmotor_sim.offline.simulate import SimulationResult, SolverConfig, simulate, summarize
from airmotor_sim.physics.model import ValveCommand
from airmotor_sim.physics.params import MotorParams

#: Names that vary the inputs rather than a model parameter.
INPUT_NAMES = ('valve_a', 'valve_b', 'load_torque')

#: Columns of a sweep's result rows after the varied names.
SUMMARY_COLUMNS = ('mean_speed', 'mean_torque', 'air_consumption', 'mean_p_a', 'mean_p_b',
                   'ripple_p_a', 'ripple_p_b')

#: Cases in flight per worker in :func:`stream_batch`: enough that no worker waits for
#: the next while the thread that hands out the cases and takes the results waits for
#: a core (with 4 per worker, the workers idled on a loaded machine), few enough that
#: they hold no memory to speak of (a case and its summary are some 2 kB).
IN_FLIGHT_PER_WORKER = 32


@dataclass(frozen=True)
class Case:
    """One motor of a batch: its parameters and its constant inputs."""

    params: MotorParams
    command: ValveCommand


def run_case(case: Case, duration: float, solver: SolverConfig = SolverConfig(),
             summary: Callable[[SimulationResult], Any] = summarize) -> Any:
    """Simulate one motor from its initial state and return its summary.

    The per-motor work of every batch and sweep, a function of picklable arguments
    (with a module-level ``summary``), so that any pool can map it over the motors.

    Parameters
    ----------
    case : Case
        The motor and its inputs.
    duration : float
        Simulated time in s.
    solver : SolverConfig
        Step size and sample interval (the summary uses the samples).
    summary : callable, optional
        What is kept of the run (the run itself is dropped); default
        :func:`airmotor_sim.offline.simulate.summarize`, the steady-state figures.

    Returns
    -------
    Any
        ``summary`` of the run.
    """
    return summary(simulate(case.params, case.command, duration, solver))


def stream_batch(cases: Iterable[Case], duration: float | Iterable[float],
                 solver: SolverConfig = SolverConfig(), workers: int | None = None,
                 summary: Callable[[SimulationResult], Any] = summarize,
                 progress: Callable[[], None] | None = None) -> Iterator[Any]:
    """Yield the summary of every case, in order, with a bounded number in flight.

    Parameters
    ----------
    cases : iterable of Case
        The motors, taken from the iterable as workers become free (a generator is
        never read far ahead: at most ``IN_FLIGHT_PER_WORKER`` cases per worker).
    duration : float or iterable of float
        Simulated time of each motor in s: one for all, or one per case.
    solver, summary
        As :func:`run_case`'s.
    workers : int, optional
        Worker threads; default: the number of CPUs.
    progress : callable, optional
        Called without arguments after each case, from the worker threads.

    Yields
    ------
    Any
        One ``summary`` per case, in the order of ``cases``.

    Raises
    ------
    ValueError
        If there are fewer durations than cases, or more.
    """
    durations = (itertools.repeat(float(duration)) if isinstance(duration, (int, float))
                 else iter(duration))
    count = workers or os.cpu_count() or 1

    def one(case: Case, case_duration: float) -> Any:
        kept = run_case(case, case_duration, solver, summary)
        if progress is not None:
            progress()
        return kept

    pending: deque[Future] = deque()
    with ThreadPoolExecutor(max_workers=count) as pool:
        try:
            for case in cases:
                case_duration = next(durations, None)
                if case_duration is None:
                    raise ValueError('fewer durations than cases')
                pending.append(pool.submit(one, case, case_duration))
                if len(pending) >= IN_FLIGHT_PER_WORKER * count:
                    yield pending.popleft().result()
            if not isinstance(duration, (int, float)) and next(durations, None) is not None:
                raise ValueError('more durations than cases')
            while pending:
                yield pending.popleft().result()
        finally:
            for future in pending:          # the caller stopped early or a case failed
                future.cancel()


def run_batch(cases: Sequence[Case], duration: float | Sequence[float],
              solver: SolverConfig = SolverConfig(), workers: int | None = None,
              summary: Callable[[SimulationResult], Any] = summarize,
              progress: Callable[[], None] | None = None) -> list[Any]:
    """Simulate every case from its initial state and return its summary.

    :func:`stream_batch` collected into a list; the arguments are its.

    Returns
    -------
    list
        One ``summary`` of each case, in order.

    Raises
    ------
    ValueError
        If the number of durations is not the number of cases.
    """
    if not isinstance(duration, (int, float)) and len(duration) != len(cases):
        raise ValueError(f'{len(duration)} durations for {len(cases)} cases')
    return list(stream_batch(cases, duration, solver, workers, summary, progress))


def grid_points(base: MotorParams, base_command: ValveCommand,
                axes: Mapping[str, Iterable[Any]]) -> Iterator[tuple[dict[str, Any], Case]]:
    """Yield the Cartesian product of varied values as cases, one at a time.

    Consecutive cases that differ in their inputs only share one :class:`MotorParams`
    (with the inputs' axes last, as in most sweeps, it is made once per motor, not once
    per load point; they are immutable).

    Parameters
    ----------
    base : MotorParams
        Parameters of every case before the varied ones are set.
    base_command : ValveCommand
        Inputs of every case before varied inputs are set.
    axes : mapping
        ``{name: values}`` for model parameters or ``valve_a``, ``valve_b``,
        ``load_torque``; the last axis varies fastest.

    Yields
    ------
    point : dict
        The varied values of the case.
    case : Case
        The validated case.

    Raises
    ------
    ParameterError
        If a varied value is invalid (naming the parameter, value and rule), when the
        case that holds it is made.
    """
    names = list(axes)
    base_values = base.as_dict()
    params, changes = base, None
    for values in itertools.product(*(list(axes[n]) for n in names)):
        point = dict(zip(names, values))
        model_changes = {k: v for k, v in point.items() if k not in INPUT_NAMES}
        if model_changes != changes:
            params = MotorParams.from_mapping({**base_values, **model_changes})
            changes = model_changes
        yield point, Case(params, _command(base_command, point))


def _command(base_command: ValveCommand, point: Mapping[str, Any]) -> ValveCommand:
    """The inputs of a grid point: the varied ones, else the base command's."""
    inputs = {k: float(point.get(k, getattr(base_command, k))) for k in INPUT_NAMES}
    for name, value in inputs.items():
        if not math.isfinite(value):
            raise ParameterError(name, value, 'must be a finite number')
    return ValveCommand(**inputs)


def grid(base: MotorParams, base_command: ValveCommand,
         axes: Mapping[str, Iterable[Any]]) -> tuple[list[dict[str, Any]], list[Case]]:
    """Return the Cartesian product of varied values as cases.

    :func:`grid_points` collected into two lists; the arguments are its.

    Returns
    -------
    points : list of dict
        The varied values of each case.
    cases : list of Case
        The validated cases.

    Raises
    ------
    ParameterError
        If a varied value is invalid (naming the parameter, value and rule).
    """
    points, cases = [], []
    for point, case in grid_points(base, base_command, axes):
        points.append(point)
        cases.append(case)
    return points, cases


def sweep_rows(base: MotorParams, base_command: ValveCommand,
               axes: Mapping[str, Sequence[Any]], duration: float,
               solver: SolverConfig = SolverConfig(),
               workers: int | None = None) -> Iterator[list[Any]]:
    """Yield the rows of a sweep, one per motor of the grid, as they are done.

    Every combination of the model parameters and every input value is checked before
    the first motor is simulated (a bad value fails at once, not after a part of the
    sweep); the cases are made again as the workers take them, so that no list of the
    motors is held.

    Parameters
    ----------
    base, base_command, axes
        The grid, as :func:`grid_points`'s.
    duration : float
        Simulated time of each motor in s.
    solver, workers
        As :func:`stream_batch`'s.

    Yields
    ------
    list
        The varied values of the motor (in the order of ``axes``), then its summary's
        :data:`SUMMARY_COLUMNS`.

    Raises
    ------
    ParameterError
        If a varied value is invalid, before any motor is simulated.
    """
    model_axes = {n: v for n, v in axes.items() if n not in INPUT_NAMES}
    for _ in grid_points(base, base_command, model_axes):          # every motor once
        pass
    for name in set(axes) & set(INPUT_NAMES):
        for value in axes[name]:
            _command(base_command, {name: value})
    order: deque[dict[str, Any]] = deque()       # the points of the cases in flight

    def cases_noting_points() -> Iterator[Case]:
        for point, case in grid_points(base, base_command, axes):
            order.append(point)
            yield case

    for summary in stream_batch(cases_noting_points(), duration, solver, workers):
        point = order.popleft()
        yield [point[n] for n in axes] + [summary[c] for c in SUMMARY_COLUMNS]
