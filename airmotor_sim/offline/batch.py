"""Many motors at once: parameter sweeps on the compiled fast path.

Each motor is simulated from rest by the same :class:`FixedStepIntegrator` the node uses;
the compiled kernel releases the GIL, so the motors are spread over worker threads, or,
given a :class:`~airmotor_sim.offline.cluster.RunPool` (``sweep --scheduler``), over the
pool's processes or a dask cluster, one :func:`run_case` per motor.
"""

from __future__ import annotations

import itertools
import math
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Mapping, Sequence

from airmotor_sim.config_schema import ParameterError
from airmotor_sim.offline.cluster import RunPool
from airmotor_sim.offline.simulate import SimulationResult, SolverConfig, simulate, summarize
from airmotor_sim.physics.model import ValveCommand
from airmotor_sim.physics.params import MotorParams

#: Names that vary the inputs rather than a model parameter.
INPUT_NAMES = ('valve_a', 'valve_b', 'load_torque')

#: Columns of a sweep's result rows after the varied names.
SUMMARY_COLUMNS = ('mean_speed', 'mean_torque', 'air_consumption', 'mean_p_a', 'mean_p_b',
                   'ripple_p_a', 'ripple_p_b')


@dataclass(frozen=True)
class Case:
    """One motor of a batch: its parameters and its constant inputs."""

    params: MotorParams
    command: ValveCommand


def run_case(job: tuple[Case, float, SolverConfig, Callable[[SimulationResult], Any]]) -> Any:
    """Simulate one case of a batch and return its summary: the work a pool maps.

    Parameters
    ----------
    job : tuple
        (case, duration in s, solver, summary function) as :func:`run_batch` takes them.
    """
    case, duration, solver, summary = job
    return summary(simulate(case.params, case.command, duration, solver))


def run_batch(cases: Sequence[Case], duration: float | Sequence[float],
              solver: SolverConfig = SolverConfig(), workers: int | None = None,
              summary: Callable[[SimulationResult], Any] = summarize,
              progress: Callable[[], None] | None = None,
              pool: RunPool | None = None) -> list[Any]:
    """Simulate every case from its initial state and return its summary.

    Parameters
    ----------
    cases : sequence of Case
        The motors.
    duration : float or sequence of float
        Simulated time of each motor in s: one for all, or one per case.
    solver : SolverConfig
        Step size and sample interval (the summary uses the samples).
    workers : int, optional
        Worker threads; default: the number of CPUs.
    summary : callable, optional
        What is kept of each run (the run itself is dropped once summarised); default
        :func:`airmotor_sim.offline.simulate.summarize`, the steady-state figures.
    progress : callable, optional
        Called without arguments after each case, from the worker threads (with a
        ``pool``: here, as results come in).
    pool : RunPool, optional
        Runs the cases instead of worker threads (``workers`` is then unused), e.g. on
        a dask cluster; ``summary`` must then be picklable (a module-level function).

    Returns
    -------
    list
        One ``summary`` of each case, in order.
    """
    durations = ([float(duration)] * len(cases) if isinstance(duration, (int, float))
                 else list(duration))
    if len(durations) != len(cases):
        raise ValueError(f'{len(durations)} durations for {len(cases)} cases')
    if pool is not None:
        return pool.map(run_case, [(case, case_duration, solver, summary)
                                   for case, case_duration in zip(cases, durations)],
                        progress and (lambda done, total: progress()))

    def one(case: Case, case_duration: float) -> Any:
        kept = run_case((case, case_duration, solver, summary))
        if progress is not None:
            progress()
        return kept

    with ThreadPoolExecutor(max_workers=workers or os.cpu_count() or 1) as pool:
        return list(pool.map(one, cases, durations))


def grid(base: MotorParams, base_command: ValveCommand,
         axes: Mapping[str, Iterable[Any]]) -> tuple[list[dict[str, Any]], list[Case]]:
    """Return the Cartesian product of varied values as cases.

    Parameters
    ----------
    base : MotorParams
        Parameters of every case before the varied ones are set.
    base_command : ValveCommand
        Inputs of every case before varied inputs are set.
    axes : mapping
        ``{name: values}`` for model parameters or ``valve_a``, ``valve_b``,
        ``load_torque``.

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
    names = list(axes)
    points, cases = [], []
    base_values = base.as_dict()
    for values in itertools.product(*(list(axes[n]) for n in names)):
        point = dict(zip(names, values))
        model_changes = {k: v for k, v in point.items() if k not in INPUT_NAMES}
        inputs = {k: float(point.get(k, getattr(base_command, k))) for k in INPUT_NAMES}
        for name, value in inputs.items():
            if not math.isfinite(value):
                raise ParameterError(name, value, 'must be a finite number')
        params = MotorParams.from_mapping({**base_values, **model_changes})
        points.append(point)
        cases.append(Case(params, ValveCommand(**inputs)))
    return points, cases
