"""Figures of a simulated run, in the layout of the paper's Figures 5-8."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)

from airmotor_sim.simulate import SimulationResult  # noqa: E402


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
    fig, (ax_p, ax_v, ax_w) = plt.subplots(3, 1, sharex=True, figsize=(8, 8))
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
    plt.close(fig)
