"""What a calibration from a recording leaves behind: the params file, a report in
Markdown and a figure of the recording against the replays (docs/characteristics.md,
"Calibrating from a recording").

The report says, for every parameter a recording may identify, whether this one did:
the fitted value with its standard error, or the base value kept and why. The figure
shows what the numbers summarise: the recorded speed and pressures over the base's and
the calibrated motor's replays, with the valve commands and the load below.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

from matplotlib.figure import Figure

from airmotor_sim.characteristics.identify import (
    RELATIVE_LIMIT,
    UNKNOWNS,
    Identification,
    Recording,
)
from airmotor_sim.characteristics.report import write_motor_params_file
from airmotor_sim.physics.params import PARAM_SPECS

_EXCITED_BY = {unknown.name: unknown.excited_by for unknown in UNKNOWNS}
_UNITS = {'speed': ('rad/s', 1.0), 'p_a': ('kPa', 1e-3), 'p_b': ('kPa', 1e-3)}


def _percent(fraction: float) -> str:
    """Return a relative uncertainty in %, or '> 1000%' (a parameter with no effect)."""
    return '> 1000%' if fraction > 10.0 else f'{fraction:.0%}'


def estimate_rows(result: Identification) -> list[tuple[str, str, str, str, str]]:
    """Return one row per parameter: name, base, calibrated, standard error, status."""
    rows = []
    for e in result.estimates:
        unit = PARAM_SPECS[e.name].unit
        unit = '' if unit == '1' else f' {unit}'
        if e.identified:
            rows.append((e.name, f'{e.base:.4g}{unit}', f'{e.value:.4g}{unit}',
                         f'{e.std_error:.2g} ({e.relative_error:.1%})', 'fitted'))
        else:
            rows.append((e.name, f'{e.base:.4g}{unit}', f'{e.value:.4g}{unit}', '-',
                         f'kept from the base: not identified (uncertainty '
                         f'{_percent(e.relative_error)} > {RELATIVE_LIMIT:.0%}; needs '
                         f'{_EXCITED_BY[e.name]})'))
    return rows


def format_estimates(result: Identification) -> list[str]:
    """Return the table of :func:`estimate_rows` as aligned text lines."""
    rows = [('parameter', 'base', 'calibrated', 'std error', 'status'),
            *estimate_rows(result)]
    widths = [max(len(row[i]) for row in rows) for i in range(4)]
    return [f'{a:<{widths[0]}s}  {b:>{widths[1]}s}  {c:>{widths[2]}s}  '
            f'{d:>{widths[3]}s}  {s}' for a, b, c, d, s in rows]


def _rms_text(rms: Mapping[str, float]) -> str:
    return ', '.join(f'{name} {value * _UNITS[name][1]:.3g} {_UNITS[name][0]}'
                     for name, value in rms.items())


def summary_lines(result: Identification) -> list[str]:
    """Return the fit's figures: delay, RMS differences before and after, replays run."""
    return [f'delay of the recorded outputs behind the model: {result.delay * 1e3:.2f} ms '
            f'(std error {result.delay_error * 1e3:.2f} ms)',
            f'RMS recorded - replayed, base motor:       {_rms_text(result.rms_base)}',
            f'RMS recorded - replayed, calibrated motor: {_rms_text(result.rms_fitted)}',
            f'{result.evaluations} replays of the recording']


def write_params(result: Identification, path: str | Path, sources: tuple[str, str],
                 node_values: Mapping[str, Any]) -> Path:
    """Write the calibrated motor as a complete motor_node params file.

    Parameters
    ----------
    result : Identification
        The calibration.
    path : str or Path
        The file to write.
    sources : tuple of str
        The recording and the base file, for the header.
    node_values : mapping
        motor_node's own parameters of the base file.

    Returns
    -------
    Path
        The file written.
    """
    header = [f'# A motor calibrated to the recording {sources[0]} by',
              f'# python -m airmotor_sim calibrate --recording, from the base {sources[1]}.',
              '# Parameters (docs/characteristics.md, "Calibrating from a recording"):',
              *(f'#   {line}' for line in format_estimates(result)),
              *(f'# {line}' for line in summary_lines(result))]
    return write_motor_params_file(result.params, header, path, node_values)


def plot_fit(result: Identification, recording: Recording, path: str | Path) -> Path:
    """Write the figure of the recording against the base's and the calibrated replays.

    Panels on one time axis: speed; chamber pressures (where recorded); valve commands
    and load torque.

    Returns
    -------
    Path
        The PNG written; its directory is created if needed.
    """
    pressures = [name for name in ('p_a', 'p_b') if name in recording.outputs]
    fig = Figure(figsize=(10, 9 if pressures else 6.5))
    axes = fig.subplots(3 if pressures else 2, 1, sharex=True)
    ax_speed, ax_inputs = axes[0], axes[-1]
    shifted = result.fitted.t + result.delay
    ax_speed.plot(recording.speed.t, recording.speed.values, '.', ms=2, color='0.3',
                  label='recorded')
    ax_speed.plot(result.base_replay.t + result.delay, result.base_replay.outputs['speed'],
                  lw=0.8, color='tab:orange', alpha=0.8, label='base')
    ax_speed.plot(shifted, result.fitted.outputs['speed'], lw=0.8, color='tab:blue',
                  label='calibrated')
    ax_speed.set_ylabel('speed [rad/s]')
    ax_speed.legend(loc='best', fontsize=8)
    if pressures:
        ax_p = axes[1]
        for name, color in zip(pressures, ('tab:red', 'tab:green')):
            series = recording.outputs[name]
            ax_p.plot(series.t, series.values * 1e-3, '.', ms=2, color=color, alpha=0.5,
                      label=f'{name} recorded')
            ax_p.plot(shifted, result.fitted.outputs[name] * 1e-3, lw=0.8, color=color,
                      label=f'{name} calibrated')
        ax_p.set_ylabel('pressure [kPa, absolute]')
        ax_p.legend(loc='best', fontsize=8, ncol=2)
    times = [t for t, _ in recording.changes] + [recording.end]
    for attribute, label in (('valve_a', 'valve A [mm]'), ('valve_b', 'valve B [mm]'),
                             ('load_torque', 'load torque [N m]')):
        scale = 1.0 if attribute == 'load_torque' else 1e3
        values = [getattr(c, attribute) * scale for _, c in recording.changes]
        ax_inputs.step(times, values + values[-1:], where='post', lw=1.0, label=label)
    ax_inputs.set_ylabel('inputs')
    ax_inputs.set_xlabel('time [s]')
    ax_inputs.legend(loc='best', fontsize=8)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.suptitle(f'{recording.source}: recorded against the replays', fontsize=9)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    return path


def write_report(result: Identification, recording: Recording, path: str | Path,
                 params_path: str | Path, figure_path: str | Path) -> Path:
    """Write the report of a calibration from a recording as Markdown.

    Parameters
    ----------
    result : Identification
        The calibration.
    recording : Recording
        What it was fitted to.
    path : str or Path
        The report to write.
    params_path, figure_path : str or Path
        The params file and the figure written beside it, named in the report.

    Returns
    -------
    Path
        The report written.
    """
    outputs = ', '.join(recording.outputs)
    inputs = ', '.join(recording.recorded)
    duration = recording.end - recording.start
    lines = [f'# Calibration from the recording {recording.source}', '',
             f'{duration:.1f} s replayed ({recording.start:.2f} s .. {recording.end:.2f} s), '
             f'{len(recording.changes)} input changes; inputs recorded: {inputs}; outputs '
             f'fitted: {outputs}. Params file: `{params_path}`.', '',
             '| parameter | base | calibrated | std error (relative) | status |',
             '|---|---|---|---|---|',
             *(f'| {" | ".join(row)} |' for row in estimate_rows(result)), '',
             *(f'- {line}' for line in summary_lines(result)), '',
             f'![recorded against the replays]({Path(figure_path).name})', '']
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text('\n'.join(lines))
    return path
