"""Exact against Fourier volume model: static and dynamic errors (the ``compare`` command).

For each number of harmonics H the comparison reports

- the static error of the series (5.1) and (5.3) against the exact V_a (3.5) and
  dV_a/dphi (3.7) over one sector, maximum and RMS, relative to the mean of the exact
  function (chamber A driving; reverse drive is the mirror image, same figures);
- the dynamic error of a simulation with ``volume_model = 'fourier'`` against the
  same simulation with ``'exact'``: the relative error of the mean speed over the
  second half of the run (as :func:`~airmotor_sim.offline.simulate.summarize`), and the RMS of
  the speed and pressure differences over the whole run, sample by sample.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from airmotor_sim.offline.simulate import (
    SimulationResult,
    SolverConfig,
    simulate,
    summarize,
)
from airmotor_sim.offline.tables import write_table_csv
from airmotor_sim.physics.fourier import chamber_series
from airmotor_sim.physics.geometry import ChamberGeometry
from airmotor_sim.physics.model import ValveCommand
from airmotor_sim.physics.params import MotorParams

#: Angles per sector at which the static errors are evaluated.
STATIC_SAMPLES = 8192


@dataclass(frozen=True)
class ComparisonRow:
    """Errors of the Fourier model with one number of harmonics (one CSV row).

    Attributes
    ----------
    harmonics : int
        Number of harmonics H.
    volume_max_error, volume_rms_error : float
        max and RMS of |V_a series - V_a| over a sector, divided by the mean of V_a.
    slope_max_error, slope_rms_error : float
        The same for dV_a/dphi, (5.3) against (3.7).
    mean_speed_exact, mean_speed_fourier : float
        Mean rotor speed over the second half of the run, rad/s.
    mean_speed_error : float
        (mean_speed_fourier - mean_speed_exact) / |mean_speed_exact|.
    rms_speed_difference : float
        RMS over the run of omega_fourier - omega_exact, rad/s.
    rms_pressure_a_difference, rms_pressure_b_difference : float
        RMS over the run of the chamber pressure differences, Pa.
    """

    harmonics: int
    volume_max_error: float
    volume_rms_error: float
    slope_max_error: float
    slope_rms_error: float
    mean_speed_exact: float
    mean_speed_fourier: float
    mean_speed_error: float
    rms_speed_difference: float
    rms_pressure_a_difference: float
    rms_pressure_b_difference: float


#: Header of the CSV written by :func:`write_comparison_csv` (SI units, errors as fractions).
COMPARISON_COLUMNS = tuple(f.name for f in dataclasses.fields(ComparisonRow))


@dataclass
class Comparison:
    """Result of :func:`compare_models`.

    Attributes
    ----------
    exact : SimulationResult
        The run with the exact volume model.
    fourier : dict[int, SimulationResult]
        The runs with the Fourier model, by number of harmonics.
    rows : list of ComparisonRow
        The errors, in the order of the requested harmonics.
    """

    exact: SimulationResult
    fourier: dict[int, SimulationResult]
    rows: list[ComparisonRow]


def static_errors(params: MotorParams, harmonics: int,
                  samples: int = STATIC_SAMPLES) -> tuple[float, float, float, float]:
    """Return the relative static errors of the series (5.1) and (5.3).

    Parameters
    ----------
    params : MotorParams
        Validated parameters (geometry).
    harmonics : int
        Number of harmonics H.
    samples : int
        Equally spaced angles over one sector.

    Returns
    -------
    tuple of float
        (max, RMS) of the V_a error and (max, RMS) of the dV_a/dphi error, each divided
        by the mean of the exact function. The maximum of the V_a error stays near half
        the jump at a vane passage for every H (Gibbs).
    """
    geometry = ChamberGeometry(params)
    series = chamber_series(params, harmonics, a_drives=True)
    phi, volume = series.volume_a.on_grid(samples)
    _, slope = series.slope_a.on_grid(samples)
    exact = np.array([geometry.volumes(p, geometry.sector_of(p, True), True) for p in phi])
    errors = []
    for approx, reference in ((volume, exact[:, 0]), (slope, exact[:, 2])):
        error = approx - reference
        scale = np.mean(reference)
        errors += [float(np.max(np.abs(error)) / scale), _rms(error) / scale]
    return tuple(errors)


def _rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(values**2)))


def compare_models(params: MotorParams, command: ValveCommand, duration: float,
                   harmonics: Sequence[int], solver: SolverConfig = SolverConfig()
                   ) -> Comparison:
    """Simulate the exact and the Fourier models with the same inputs and compare them.

    Parameters
    ----------
    params : MotorParams
        Validated parameters; ``volume_model`` and ``fourier_harmonics`` are replaced.
    command : ValveCommand
        Constant inputs.
    duration : float
        Simulated time in s.
    harmonics : sequence of int
        The numbers of harmonics to compare.
    solver : SolverConfig
        Step and sample interval, the same for every run.

    Returns
    -------
    Comparison
        The runs and one row of errors per number of harmonics.

    Raises
    ------
    ParameterError
        If a number of harmonics is invalid for this geometry.
    """
    variants = {h: params.replace(volume_model='fourier', fourier_harmonics=h)
                for h in harmonics}
    exact = simulate(params.replace(volume_model='exact'), command, duration, solver)
    speed_exact = summarize(exact)['mean_speed']
    fourier, rows = {}, []
    for h, variant in variants.items():
        run = simulate(variant, command, duration, solver)
        speed = summarize(run)['mean_speed']
        fourier[h] = run
        rows.append(ComparisonRow(
            h, *static_errors(params, h), speed_exact, speed,
            (speed - speed_exact) / abs(speed_exact) if speed_exact else math.nan,
            _rms(run['omega'] - exact['omega']), _rms(run['p_a'] - exact['p_a']),
            _rms(run['p_b'] - exact['p_b'])))
    return Comparison(exact, fourier, rows)


def format_comparison(comparison: Comparison) -> str:
    """Return the comparison as an aligned text table (errors in %, speeds in rad/s)."""
    head = (f"{'H':>5} {'V_a max':>8} {'V_a rms':>8} {'dV max':>8} {'dV rms':>8}"
            f" {'speed':>8} {'speed':>8} {'rms':>7} {'rms':>8} {'rms':>8}\n"
            f"{'':>5} {'err %':>8} {'err %':>8} {'err %':>8} {'err %':>8}"
            f" {'rad/s':>8} {'err %':>8} {'dw':>7} {'dP_a kPa':>8} {'dP_b kPa':>8}")
    lines = [head]
    for r in comparison.rows:
        lines.append(
            f'{r.harmonics:>5d} {100 * r.volume_max_error:>8.2f} {100 * r.volume_rms_error:>8.3f}'
            f' {100 * r.slope_max_error:>8.2f} {100 * r.slope_rms_error:>8.3f}'
            f' {r.mean_speed_fourier:>8.3f} {100 * r.mean_speed_error:>+8.3f}'
            f' {r.rms_speed_difference:>7.3f} {r.rms_pressure_a_difference / 1e3:>8.2f}'
            f' {r.rms_pressure_b_difference / 1e3:>8.2f}')
    return '\n'.join(lines)


def write_comparison_csv(comparison: Comparison, path: str | Path) -> None:
    """Write one row per number of harmonics, header :data:`COMPARISON_COLUMNS`.

    Parameters
    ----------
    comparison : Comparison
        The comparison.
    path : str or Path
        Output file; its directory is created if needed.
    """
    write_table_csv(path, COMPARISON_COLUMNS,
                    (dataclasses.astuple(row) for row in comparison.rows))
