"""Offline simulation: run the model with constant inputs, sample it, summarise it."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from airmotor_sim.offline.tables import write_array_csv
from airmotor_sim.physics.cells import CellIntegrator, CellMotorModel, cell_columns, motor_model
from airmotor_sim.physics.integrators import (
    BS3,
    RK4,
    SAMPLE_COLUMNS,
    ErrorControlledIntegrator,
    FixedStepIntegrator,
)
from airmotor_sim.physics.model import AirMotorModel, ValveCommand
from airmotor_sim.physics.params import MotorParams

#: Columns of the CSV (and NPZ) written by :func:`write_csv` (:func:`write_run`), SI
#: units, absolute pressures; with ``volume_model: cells`` followed by the cell
#: pressures ``p_cell_0`` ... (Pa, :func:`output_columns`).
CSV_COLUMNS = SAMPLE_COLUMNS[:10] + ('x_a', 'x_b')


#: The offline solvers by name: the embedded pair under error control (the default) and
#: the node's RK4 (``max_step`` its step), to reproduce offline what motor_node computes.
METHODS = ('bs3', 'rk4')


@dataclass(frozen=True)
class SolverConfig:
    """How the offline simulator integrates and samples.

    Attributes
    ----------
    method : str
        'bs3' (default): Bogacki-Shampine 3(2) with step-size control
        (:class:`~airmotor_sim.physics.integrators.ErrorControlledIntegrator`); 'rk4':
        the node's integrator, RK4 at ``max_step``
        (:class:`~airmotor_sim.physics.integrators.FixedStepIntegrator`).
    rtol, atol : float
        Relative tolerance, and absolute tolerance as a fraction of each state's scale
        (1 rad, 100 rad/s, supply pressure, chamber gas mass at supply). At the defaults
        (1e-6, 1e-6) the mean speed is within 1e-3 and the pressures within 1 kPa of the
        tight reference for every motor of the envelope of
        :data:`airmotor_sim.offline.accuracy.PARAMETER_RANGES` (test_accuracy.py;
        the measured worst cases are in docs/model.md).
    max_step : float
        Upper bound of the step in s ('rk4': the step).
    sample_interval : float
        Interval between output samples in s.
    """

    method: str = 'bs3'
    rtol: float = 1e-6
    atol: float = 1e-6
    max_step: float = 1e-3
    sample_interval: float = 1e-3

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f'method = {self.method!r}: must be one of '
                             f'{", ".join(METHODS)}')
        for name in ('rtol', 'atol', 'max_step', 'sample_interval'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'{name} = {value!r}: must be a finite number > 0')

    def integrator(self, model: AirMotorModel | CellMotorModel
                   ) -> FixedStepIntegrator | ErrorControlledIntegrator | CellIntegrator:
        """Return the integrator these settings describe, for ``model``."""
        if isinstance(model, CellMotorModel):
            return CellIntegrator(model, self.max_step, RK4 if self.method == 'rk4' else BS3,
                                  rtol=self.rtol, atol=self.atol)
        if self.method == 'rk4':
            return FixedStepIntegrator(model, self.max_step, rtol=self.rtol, atol=self.atol)
        return ErrorControlledIntegrator(model, self.max_step, rtol=self.rtol, atol=self.atol)


@dataclass
class SimulationResult:
    """Sampled trajectory of a run: one array per column, all of the same length.

    Attributes
    ----------
    columns : dict[str, numpy.ndarray]
        ``CSV_COLUMNS`` plus ``m_a``, ``m_b`` (chamber masses, kg) and ``m_supplied``,
        ``m_exhausted`` (cumulative mass through the supply and exhaust ports, kg); with
        ``volume_model: cells`` also ``p_cell_0`` ... ``p_cell_{N-1}`` (Pa).
    params : MotorParams
        The parameters of the run.
    command : ValveCommand
        The constant inputs of the run.
    """

    columns: dict[str, np.ndarray]
    params: MotorParams
    command: ValveCommand = field(default_factory=ValveCommand)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]


def simulate(params: MotorParams, command: ValveCommand, duration: float,
             solver: SolverConfig = SolverConfig()) -> SimulationResult:
    """Simulate the motor from its initial state with constant inputs.

    Parameters
    ----------
    params : MotorParams
        Validated parameters.
    command : ValveCommand
        Valve spool displacements (m) and load torque (N m), held constant.
    duration : float
        Simulated time in s (> 0).
    solver : SolverConfig
        Method, tolerances, step bound and output interval.

    Returns
    -------
    SimulationResult
        Samples at t = 0, dt, 2 dt, ... up to ``duration``.

    Raises
    ------
    ValueError
        If ``duration`` or an input is not finite, or ``duration`` <= 0.
    """
    if not (math.isfinite(duration) and duration > 0.0):
        raise ValueError(f'duration = {duration!r}: must be a finite number > 0')
    for name in ('valve_a', 'valve_b', 'load_torque'):
        if not math.isfinite(getattr(command, name)):
            raise ValueError(f'{name} = {getattr(command, name)!r}: must be finite')
    model = motor_model(params)
    integrator = solver.integrator(model)
    samples = int(round(duration / solver.sample_interval))
    rows, _ = integrator.sample(model.initial_state(), command, solver.sample_interval, samples)
    names = SAMPLE_COLUMNS + (cell_columns(params.vanes) if params.volume_model == 'cells'
                              else ())
    return SimulationResult({n: rows[:, i] for i, n in enumerate(names)}, params, command)


def summarize(result: SimulationResult) -> dict[str, float]:
    """Return steady-state figures over the second half of a run.

    Parameters
    ----------
    result : SimulationResult
        A simulated run.

    Returns
    -------
    dict[str, float]
        ``mean_speed`` (rad/s), ``ripple_p_a`` and ``ripple_p_b`` (peak-to-peak, Pa),
        ``mean_p_a``, ``mean_p_b`` (Pa), ``mean_torque`` (N m) and
        ``air_consumption`` (mean mass flow from the supply, kg/s).
    """
    t = result['t']
    half = t >= t[-1] / 2
    span = t[half][-1] - t[half][0]
    supplied = result['m_supplied'][half]
    return {
        'mean_speed': float(np.mean(result['omega'][half])),
        'mean_p_a': float(np.mean(result['p_a'][half])),
        'mean_p_b': float(np.mean(result['p_b'][half])),
        'ripple_p_a': float(np.ptp(result['p_a'][half])),
        'ripple_p_b': float(np.ptp(result['p_b'][half])),
        'mean_torque': float(np.mean(result['torque'][half])),
        'air_consumption': float((supplied[-1] - supplied[0]) / span) if span > 0 else 0.0,
    }


def format_summary(summary: dict[str, float]) -> str:
    """Return the summary as aligned text lines with units."""
    lines = [
        ('mean speed', f"{summary['mean_speed']:.3f} rad/s "
                       f"({summary['mean_speed'] * 30 / math.pi:.1f} rpm)"),
        ('mean torque', f"{summary['mean_torque']:.4f} N m"),
        ('chamber A pressure', f"mean {summary['mean_p_a'] / 1e3:.1f} kPa, "
                               f"ripple {summary['ripple_p_a'] / 1e3:.2f} kPa p-p"),
        ('chamber B pressure', f"mean {summary['mean_p_b'] / 1e3:.1f} kPa, "
                               f"ripple {summary['ripple_p_b'] / 1e3:.2f} kPa p-p"),
        ('air consumption', f"{summary['air_consumption'] * 1e3:.3f} g/s"),
    ]
    return '\n'.join(f'{name:<20s}{value}' for name, value in lines)


def output_columns(result: SimulationResult) -> tuple[str, ...]:
    """Return the columns a run is written with: :data:`CSV_COLUMNS`, then the cell
    pressures of a cell-model run."""
    return CSV_COLUMNS + tuple(name for name in result.columns if name.startswith('p_cell_'))


def write_csv(result: SimulationResult, path: str | Path) -> None:
    """Write the run as CSV with a header row and the columns of :data:`CSV_COLUMNS`
    (and the cell pressures of a cell-model run).

    Each number to 15 significant digits
    (:func:`~airmotor_sim.offline.tables.write_array_csv`).

    Parameters
    ----------
    result : SimulationResult
        The run.
    path : str or Path
        Output file; its directory is created if needed.
    """
    names = output_columns(result)
    write_array_csv(path, names, np.column_stack([result[name] for name in names]))


def write_npz(result: SimulationResult, path: str | Path) -> None:
    """Write the run as an uncompressed NumPy ``.npz``: one array per column of
    :func:`output_columns`, under its name, every bit of every number kept.

    Parameters
    ----------
    result : SimulationResult
        The run.
    path : str or Path
        Output file, named ``*.npz``; its directory is created if needed.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open('wb') as stream:               # as named: savez would append .npz
        np.savez(stream, **{name: result[name] for name in output_columns(result)})


def write_run(result: SimulationResult, path: str | Path) -> None:
    """Write the run as NPZ (:func:`write_npz`) if its file name ends in ``.npz``, else
    as CSV (:func:`write_csv`), as ``simulate --output`` does."""
    (write_npz if Path(path).suffix.lower() == '.npz' else write_csv)(result, path)
