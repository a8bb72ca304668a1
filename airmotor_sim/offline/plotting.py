"""Figures of a simulated run, in the layout of the paper's Figures 5-8, and of a
comparison of the volume models (a motor's catalogue figure is
:func:`airmotor_sim.characteristics.report.plot_characteristics`).

Figures are built with matplotlib's object API (:class:`matplotlib.figure.Figure`), which
draws to a file without pyplot, so that importing this module leaves the user's
matplotlib backend as it was.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.figure import Figure

from airmotor_sim.offline.compare import Comparison
from airmotor_sim.offline.simulate import SimulationResult
from airmotor_sim.physics.fourier import chamber_series
from airmotor_sim.physics.geometry import ChamberGeometry


def plot_run(result: SimulationResult, path: str | Path, title: str = '') -> None:
    """Write a PNG of chamber pressures, chamber volumes and rotor speed against time.

    Parameters
    ----------
    result : SimulationResult
        The run to plot.
    path : str or Path
        Output PNG file; its directory is created if needed.
    title : str
        Figure title; by default it names N, the valve openings and the transition.
    """
    params, command = result.params, result.command
    if not title:
        title = (f'N = {params.vanes}, X_a = {command.valve_a * 1e3:g} mm, '
                 f'X_b = {command.valve_b * 1e3:g} mm, load {command.load_torque:g} N m, '
                 f'{params.vane_transition} vane transition')
    t = result['t']
    fig = Figure(figsize=(8, 8))
    ax_p, ax_v, ax_w = fig.subplots(3, 1, sharex=True)
    ax_p.plot(t, result['p_a'] / 1e3, label='P_a (chamber A)')
    ax_p.plot(t, result['p_b'] / 1e3, label='P_b (chamber B)')
    ax_p.set_ylabel('pressure [kPa, absolute]')
    ax_v.plot(t, result['v_a'] * 1e6, label='V_a')
    ax_v.plot(t, result['v_b'] * 1e6, label='V_b')
    ax_v.set_ylabel('volume [cm$^3$]')
    ax_w.plot(t, result['omega'], color='tab:green', label='omega')
    ax_w.set_ylabel('speed [rad/s]')
    ax_w.set_xlabel('time [s]')
    for ax in (ax_p, ax_v, ax_w):
        ax.grid(True, alpha=0.3)
        ax.legend(loc='best')
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)


def plot_comparison(comparison: Comparison, path: str | Path) -> None:
    """Write a PNG overlaying the exact and the Fourier models (paper Section V).

    Left: V_a, V_b and dV_a/dphi against the angle over two sectors, exact (3.5)-(3.7)
    and the series (5.1)-(5.3) for each number of harmonics. Right: the chamber
    pressures and the rotor speed of the runs against time.

    Parameters
    ----------
    comparison : Comparison
        The result of :func:`airmotor_sim.offline.compare.compare_models`.
    path : str or Path
        Output PNG file (80 dpi); its directory is created if needed.
    """
    exact = comparison.exact
    params, command = exact.params, exact.command
    geometry = ChamberGeometry(params)
    low, _ = geometry.sector_bounds(0, True)
    phi = np.linspace(low, low + 2 * geometry.sector_angle, 2001)
    volumes = np.array([geometry.volumes(p, geometry.sector_of(p, True), True) for p in phi])
    colors = colormaps['viridis'](np.linspace(0.0, 0.85, len(comparison.fourier)))
    fig = Figure(figsize=(10, 6.5))
    (ax_v, ax_p), (ax_s, ax_w) = fig.subplots(2, 2)
    deg = np.degrees(phi)
    ax_v.plot(deg, volumes[:, 0] * 1e6, 'k', lw=1.5, label='exact V_a')
    ax_v.plot(deg, volumes[:, 1] * 1e6, 'k--', lw=1.5, label='exact V_b')
    ax_s.plot(deg, volumes[:, 2] * 1e6, 'k', lw=1.5, label='exact (3.7)')
    t = exact['t']
    ax_p.plot(t, exact['p_a'] / 1e3, 'k', lw=1.5, label='exact P_a')
    ax_p.plot(t, exact['p_b'] / 1e3, 'k--', lw=1.5, label='exact P_b')
    ax_w.plot(t, exact['omega'], 'k', lw=1.5, label='exact')
    for color, (harmonics, run) in zip(colors, comparison.fourier.items()):
        series = chamber_series(params, harmonics)
        label = f'H = {harmonics}'
        ax_v.plot(deg, series.volume_a(phi) * 1e6, color=color, lw=1, label=label)
        ax_v.plot(deg, series.volume_b(phi) * 1e6, color=color, lw=1, ls='--')
        ax_s.plot(deg, series.slope_a(phi) * 1e6, color=color, lw=1, label=label)
        ax_p.plot(t, run['p_a'] / 1e3, color=color, lw=1, label=label)
        ax_p.plot(t, run['p_b'] / 1e3, color=color, lw=1, ls='--')
        ax_w.plot(t, run['omega'], color=color, lw=1, label=label)
    ax_v.set_ylabel('V_a (solid), V_b (dashed) [cm$^3$]')
    ax_s.set_ylabel('dV_a/dphi [cm$^3$/rad]')
    ax_s.set_xlabel('rotor angle phi [deg]')
    ax_p.set_ylabel('P_a (solid), P_b (dashed) [kPa abs]')
    ax_w.set_ylabel('speed [rad/s]')
    ax_w.set_xlabel('time [s]')
    for ax in (ax_v, ax_s, ax_p, ax_w):
        ax.grid(True, alpha=0.3)
        ax.legend(loc='best', fontsize=7)
    fig.suptitle(f'exact and Fourier volume models: N = {params.vanes}, '
                 f'X_a = {command.valve_a * 1e3:g} mm, X_b = {command.valve_b * 1e3:g} mm, '
                 f'load {command.load_torque:g} N m, {params.vane_transition} vane transition',
                 fontsize=10)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80, pil_kwargs={'optimize': True})
