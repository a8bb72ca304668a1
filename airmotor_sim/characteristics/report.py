"""What the measurements and the calibration leave behind: tables, files and a figure.

:func:`write_tables` writes characteristics.csv (every operating point) and summary.csv
(the datasheet figures per supply pressure), :func:`format_summary_table` prints the
latter, :func:`plot_characteristics` draws the catalogue figure; for a calibration,
:func:`format_residuals`, :func:`format_changes` and :func:`format_checks` print what
was met, changed and checked, and
:func:`write_params_file` writes a motor_node params file of the calibrated motor.

Figures are built with matplotlib's object API (:class:`matplotlib.figure.Figure`), which
draws to a file without pyplot, so that importing this module leaves the user's
matplotlib backend as it was.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
from matplotlib import colormaps
from matplotlib.figure import Figure

from airmotor_sim.characteristics.calibrate import CalibrationResult
from airmotor_sim.characteristics.datasheet import Datasheet
from airmotor_sim.characteristics.measure import RUNNING, Characteristic, efficiency
from airmotor_sim.characteristics.units import (
    RPM_PER_RAD_S,
    gauge_bar,
    normal_litres_per_minute,
)
from airmotor_sim.driver.motor_parameters import MotorNodeParameters
from airmotor_sim.driver.node_config import NODE_SPECS
from airmotor_sim.offline.tables import write_table_csv
from airmotor_sim.physics.params import PARAM_SPECS, MotorParams

#: Columns of characteristics.csv: one row per supply pressure and load point.
POINT_COLUMNS = ('supply_pressure_pa', 'supply_pressure_bar_gauge', 'load_fraction',
                 'status', 'speed_rad_s', 'speed_rpm', 'torque_nm', 'power_w',
                 'air_consumption_g_s', 'air_consumption_nl_min', 'efficiency',
                 'revolutions', 'simulated_s')
#: Columns of summary.csv: one row per supply pressure.
DATASHEET_COLUMNS = ('supply_pressure_pa', 'supply_pressure_bar_abs',
                     'supply_pressure_bar_gauge', 'free_speed_rad_s', 'free_speed_rpm',
                     'stall_torque_nm', 'starting_torque_min_nm', 'starting_torque_mean_nm',
                     'max_power_w', 'speed_at_max_power_rad_s', 'speed_at_max_power_rpm',
                     'torque_at_max_power_nm', 'air_at_max_power_g_s', 'air_at_max_power_nl_min',
                     'air_at_free_speed_g_s', 'air_at_free_speed_nl_min',
                     'air_at_standstill_g_s', 'air_at_standstill_nl_min',
                     'specific_air_nl_per_kj', 'efficiency_at_max_power')


def point_rows(curves: Sequence[Characteristic]) -> list[list]:
    """Return the rows of characteristics.csv (:data:`POINT_COLUMNS`)."""
    rows = []
    for curve in curves:
        params = curve.params
        for p in curve.points:
            rows.append([
                params.supply_pressure, gauge_bar(params), p.load_fraction, p.status,
                p.speed, p.speed * RPM_PER_RAD_S, p.torque, p.power,
                p.air_consumption * 1e3,
                normal_litres_per_minute(p.air_consumption, params.gas_constant),
                efficiency(params, p.power, p.air_consumption), p.revolutions, p.duration])
    return rows


def summary_row(curve: Characteristic) -> list[float]:
    """Return the row of summary.csv (:data:`DATASHEET_COLUMNS`) of one curve."""
    s, params = curve.summary, curve.params
    r = params.gas_constant

    def nl_min(mass_flow: float) -> float:
        return normal_litres_per_minute(mass_flow, r)

    return [s.supply_pressure, s.supply_pressure / 1e5, gauge_bar(params), s.free_speed,
            s.free_speed * RPM_PER_RAD_S, s.stall_torque, s.starting_torque_min,
            s.starting_torque_mean, s.max_power, s.speed_at_max_power,
            s.speed_at_max_power * RPM_PER_RAD_S, s.torque_at_max_power,
            s.air_at_max_power * 1e3, nl_min(s.air_at_max_power), s.air_at_free_speed * 1e3,
            nl_min(s.air_at_free_speed), s.air_at_standstill * 1e3,
            nl_min(s.air_at_standstill),
            (nl_min(s.air_at_max_power) / 60.0 / (s.max_power / 1e3) if s.max_power > 0.0
             else math.nan),
            s.efficiency_at_max_power]


#: Rows of the printed table: label, unit, summary.csv column, scale, format.
_TABLE_ROWS = (
    ('supply pressure, absolute', 'bar', 'supply_pressure_bar_abs', 1.0, '.2f'),
    ('supply pressure, gauge', 'bar', 'supply_pressure_bar_gauge', 1.0, '.2f'),
    ('free speed', 'rpm', 'free_speed_rpm', 1.0, '.0f'),
    ('stall torque', 'N m', 'stall_torque_nm', 1.0, '.3f'),
    ('starting torque, minimum', 'N m', 'starting_torque_min_nm', 1.0, '.3f'),
    ('starting torque, mean', 'N m', 'starting_torque_mean_nm', 1.0, '.3f'),
    ('maximum power', 'W', 'max_power_w', 1.0, '.1f'),
    ('speed at maximum power', 'rpm', 'speed_at_max_power_rpm', 1.0, '.0f'),
    ('torque at maximum power', 'N m', 'torque_at_max_power_nm', 1.0, '.3f'),
    ('air at maximum power', 'g/s', 'air_at_max_power_g_s', 1.0, '.3f'),
    ('air at maximum power', 'Nl/min', 'air_at_max_power_nl_min', 1.0, '.1f'),
    ('air at free speed', 'g/s', 'air_at_free_speed_g_s', 1.0, '.3f'),
    ('air at free speed', 'Nl/min', 'air_at_free_speed_nl_min', 1.0, '.1f'),
    ('air at standstill', 'Nl/min', 'air_at_standstill_nl_min', 1.0, '.2f'),
    ('specific air consumption', 'Nl/kJ', 'specific_air_nl_per_kj', 1.0, '.2f'),
    ('efficiency at maximum power', '%', 'efficiency_at_max_power', 100.0, '.1f'),
)


def format_summary_table(curves: Sequence[Characteristic]) -> str:
    """Return the datasheet figures as a text table, one column per supply pressure.

    A figure the curve does not have (no running point) shows as ``-``.
    """
    rows = [dict(zip(DATASHEET_COLUMNS, summary_row(c))) for c in curves]
    header = f"{'':<29s}{'unit':<8s}" + ''.join(
        f"{f'{c.params.supply_pressure / 1e5:.3g} bar':>12s}" for c in curves)
    lines = [header, '-' * len(header)]
    for label, unit, column, scale, spec in _TABLE_ROWS:
        cells = (format(row[column] * scale, spec) if math.isfinite(row[column]) else '-'
                 for row in rows)
        lines.append(f'{label:<29s}{unit:<8s}' + ''.join(f'{c:>12s}' for c in cells))
    return '\n'.join(lines)


def write_tables(curves: Sequence[Characteristic], directory: str | Path) -> list[Path]:
    """Write characteristics.csv and summary.csv into a directory.

    Parameters
    ----------
    curves : sequence of Characteristic
        The curves of one motor at its supply pressures.
    directory : str or Path
        Output directory, created if needed.

    Returns
    -------
    list of Path
        The files written.
    """
    directory = Path(directory)
    return [write_table_csv(directory / 'characteristics.csv', POINT_COLUMNS,
                            point_rows(curves)),
            write_table_csv(directory / 'summary.csv', DATASHEET_COLUMNS,
                            [summary_row(c) for c in curves])]


def plot_characteristics(curves: Sequence[Characteristic], path: str | Path,
                         title: str = '') -> None:
    """Write a catalogue-style PNG: torque, power and air consumption against speed.

    One curve per supply pressure through its operating points by increasing load: dots
    where the motor runs, crosses where it stalled (at zero speed), and a square at zero
    speed for the air consumed with the rotor held (leakage). Speed in rpm.

    Parameters
    ----------
    curves : sequence of Characteristic
        The result of :func:`airmotor_sim.characteristics.measure.measure_characteristics`.
    path : str or Path
        Output PNG file (90 dpi); its directory is created if needed.
    title : str
        Figure title; by default it names N, the opening and the models.
    """
    params = curves[0].params
    if not title:
        title = (f'N = {params.vanes}, valves at {curves[0].opening * 1e3:g} mm, '
                 f'{params.flow_model} flow, {params.thermal_model} thermal model, '
                 f'{params.vane_transition} vane transition')
    colors = colormaps['viridis'](np.linspace(0.0, 0.85, len(curves)))
    fig = Figure(figsize=(7, 9))
    ax_m, ax_p, ax_q = fig.subplots(3, 1, sharex=True)
    for color, curve in zip(colors, curves):
        r = curve.params.gas_constant
        rpm = np.array([p.speed for p in curve.points]) * RPM_PER_RAD_S
        panels = ((ax_m, [p.torque for p in curve.points]),
                  (ax_p, [p.power for p in curve.points]),
                  (ax_q, [normal_litres_per_minute(p.air_consumption, r)
                          for p in curve.points]))
        runs = np.array([p.status == RUNNING for p in curve.points])
        label = (f'{curve.params.supply_pressure / 1e5:.3g} bar abs '
                 f'({gauge_bar(curve.params):.2f} bar g)')
        for ax, values in panels:
            values = np.array(values)
            ax.plot(rpm, values, '-', color=color, lw=1.2,
                    label=label if ax is ax_m else None)
            ax.plot(rpm[runs], values[runs], 'o', color=color, ms=3)
            ax.plot(rpm[~runs], values[~runs], 'x', color=color, ms=6)
        ax_q.plot([0.0], [normal_litres_per_minute(curve.summary.air_at_standstill, r)], 's',
                  color=color, ms=5, mfc='none')
    top_speed = max(p.speed for c in curves for p in c.points) * RPM_PER_RAD_S
    ax_m.set_ylabel('torque [N m]')
    ax_p.set_ylabel('power [W]')
    ax_q.set_ylabel('air consumption [Nl/min, ANR]')
    ax_q.set_xlabel('speed [rpm]')
    for ax in (ax_m, ax_p, ax_q):
        ax.grid(True, alpha=0.3)
        ax.set_xlim(-0.02 * top_speed, 1.03 * top_speed)
        ax.set_ylim(bottom=0.0)
    ax_m.legend(loc='upper right', fontsize=8)
    ax_q.text(0.02, 0.95, 'dots: running, crosses: stalled, squares: rotor held (leakage)',
              transform=ax_q.transAxes, fontsize=7, va='top')
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90, pil_kwargs={'optimize': True})


def _yaml_value(value: Any) -> str:
    """Return a scalar as YAML that both PyYAML and the ROS 2 params parser read back."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, str):
        return '"' + value.replace('\\', '\\\\').replace('"', '\\"') + '"'
    if isinstance(value, float):
        text = repr(value)
        mantissa, e, exponent = text.partition('e')
        if e and '.' not in mantissa:
            text = f'{mantissa}.0e{exponent}'     # PyYAML reads 1e-09 as a string
        return text
    return str(value)


def format_residuals(result: CalibrationResult) -> list[str]:
    """Return the table of the fit's targets against the model's figures, one line each:
    the datasheet's figures at each of its pressures, then any catalogue factors."""
    rows = [(r.label, r.given, r.model, f'{r.residual:+.2%}') for r in result.figures]
    rows.insert(0, ('figure', 'datasheet', 'model', 'residual'))
    widths = [max(len(row[i]) for row in rows) for i in range(4)]
    return [f'{a:<{widths[0]}s}  {b:>{widths[1]}s}  {c:>{widths[2]}s}  {d:>{widths[3]}s}'
            for a, b, c, d in rows]


def format_changes(result: CalibrationResult) -> list[str]:
    """Return one line per parameter the calibration changed: base and calibrated value."""
    return [f'{name:<22s}{getattr(result.base, name):>12.4g} -> '
            f'{getattr(result.params, name):<12.4g} {PARAM_SPECS[name].unit}'
            for name in PARAM_SPECS
            if getattr(result.base, name) != getattr(result.params, name)]


def format_checks(result: CalibrationResult) -> list[str]:
    """Return one line per plausibility rule: the motor's value, its range, ok or not."""
    return [f"{'ok ' if check.ok else 'NO '} {check}" for check in result.checks]


def write_params_file(result: CalibrationResult, sheet: Datasheet, path: str | Path,
                      sources: tuple[str, str], node_values: Mapping[str, Any]) -> Path:
    """Write a complete motor_node params file of the calibrated motor.

    Parameters
    ----------
    result : CalibrationResult
        The calibration.
    sheet : Datasheet
        Its datasheet (for the header).
    path : str or Path
        The file to write; its directory is created if needed.
    sources : tuple of str
        The datasheet and base file names, for the header.
    node_values : mapping
        motor_node's own parameters of the base file; the others take their defaults.

    Returns
    -------
    Path
        The file written.
    """
    title = f' ({sheet.name})' if sheet.name else ''
    header = [f'# A motor calibrated to the datasheet {sources[0]}{title} by',
              f'# python -m airmotor_sim calibrate, from the base {sources[1]}.',
              (f"# The model's figures at {sheet.given['supply_pressure']}, valves at full "
               f'opening (docs/characteristics.md):'),
              *(f'#   {line}' for line in format_residuals(result)),
              '# Changed from the base:',
              *(f'#   {line}' for line in format_changes(result)),
              '# What catalogue motors obey (docs/characteristics.md, "Plausible or refused"):',
              *(f'#   {line}' for line in format_checks(result))]
    return write_motor_params_file(result.params, header, path, node_values)


def write_motor_params_file(params: MotorParams, header: Sequence[str], path: str | Path,
                            node_values: Mapping[str, Any]) -> Path:
    """Write a complete motor_node params file (the layout of config/motor.yaml).

    Parameters
    ----------
    params : MotorParams
        The motor.
    header : sequence of str
        Comment lines (each starting with ``#``) that say where the motor comes from.
    path : str or Path
        The file to write; its directory is created if needed.
    node_values : mapping
        motor_node's own parameters to keep (of the base file); the others take their
        defaults.

    Returns
    -------
    Path
        The file written.
    """
    lines = [*header,
             '# Use: ros2 run airmotor_sim motor_node --ros-args --params-file THIS_FILE',
             '#      python -m airmotor_sim characteristics --params THIS_FILE --output DIR',
             '/**:', '  ros__parameters:']
    values = {**MotorNodeParameters.DEFAULTS, **params.as_dict(),
              **{k: v for k, v in node_values.items() if k in NODE_SPECS}}
    for name, value in values.items():
        spec = MotorNodeParameters.SPECS[name]
        unit = f' [{spec.unit}]' if spec.unit and spec.unit != '1' else ''
        lines.append(f'    {name}: {_yaml_value(value)}  # {spec.description}{unit}')
    # The model's parameters come first in the table, then the node's own.
    lines.insert(len(lines) - len(NODE_SPECS),
                 "    # motor_node's own parameters (the offline simulator ignores them):")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text('\n'.join(lines) + '\n')
    return path
