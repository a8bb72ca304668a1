"""The cell model (``volume_model: cells``, issue 30): offline speed beside the lumped model,
and the figures and tables of docs/model.md ("Beyond the paper: every cell its own volume").

- offline: for N = 4, 8, 16, 32, 1 s from rest with valve A at +2 mm and valve B at
  -2 mm, sampled every 1 ms, the CPU time (of this process: steadier than wall time on
  a shared machine) per simulated second of ``simulate`` at its defaults (BS3,
  rtol = atol = 1e-6) with the cells and with the lumped exact model (conservative vane
  transition), measured in the same run (best of ``--repeat``), and their ratio; the
  node's RK4 (max_step 1e-3 s) likewise;
- lumped against cells: mean speed, mean port pressures, torque ripple, air consumption
  at N = 4, 8, 16 (sealing angle 30 deg, conservative transition);
- the blow-by map: for N = 3 ... 16 the share of rotor angles at which a cell is open to
  both ports (sealing angle 30 deg), written as docs/img/cells_blow_by.svg;
- the geometry: rotor, stator, vanes, ports and the cells of an 8-vane motor at phi = 0,
  written as docs/img/cells_geometry.svg;
- the pressure of a cell over a revolution at N = 8 with ports of 90 deg (a trapped cell
  between them), docs/img/cells_trapped.svg.

Usage: python bench/cells.py [--output out/bench/cells.csv] [--repeat 3] [--figures docs/img]
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path
from typing import Callable

import matplotlib
import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Wedge

from airmotor_sim.harness.host import load_average, machine
from airmotor_sim.offline.simulate import SolverConfig, simulate, summarize
from airmotor_sim.offline.tables import print_table, write_table_csv
from airmotor_sim.physics.cells import CellMotorModel
from airmotor_sim.physics.model import ValveCommand
from airmotor_sim.physics.params import MotorParams

COMMAND = ValveCommand(0.002, -0.002, 0.0)
DURATION = 1.0
# Reproducible SVGs: no date, fixed element ids.
matplotlib.rcParams['svg.hashsalt'] = 'airmotor_sim'
SVG_METADATA = {'Date': None}


def cells_params(vanes: int, **changes) -> MotorParams:
    return MotorParams(vanes=vanes, volume_model='cells', vane_transition='conservative',
                       **changes)


def best_cpu_time(function: Callable[[], object], repeat: int) -> float:
    """Return the least CPU time of this process over ``repeat`` calls, in s."""
    best = math.inf
    for _ in range(repeat):
        start = time.process_time()
        function()
        best = min(best, time.process_time() - start)
    return best


def offline_rows(repeat: int) -> list[tuple]:
    rows = []
    for vanes in (4, 8, 16, 32):
        for method, solver in (('bs3', SolverConfig()),
                               ('rk4 node', SolverConfig(method='rk4', max_step=1e-3))):
            cell = cells_params(vanes)
            lumped = cell.replace(volume_model='exact')
            t_cells = best_cpu_time(lambda: simulate(cell, COMMAND, DURATION, solver), repeat)
            t_lumped = best_cpu_time(lambda: simulate(lumped, COMMAND, DURATION, solver),
                                     repeat)
            rows.append((vanes, method, t_lumped / DURATION, t_cells / DURATION,
                         t_cells / t_lumped))
    return rows


def comparison_rows() -> list[tuple]:
    rows = []
    for vanes in (4, 8, 16):
        cell = cells_params(vanes)
        for label, params in (('lumped', cell.replace(volume_model='exact')), ('cells', cell)):
            result = simulate(params, COMMAND, 2.0)
            s = summarize(result)
            half = result['t'] >= 1.0
            rows.append((vanes, label, s['mean_speed'], s['mean_p_a'], s['mean_p_b'],
                         float(np.ptp(result['torque'][half])), s['air_consumption']))
    return rows


def blow_by_share(vanes: int, sealing: float = math.pi / 6, samples: int = 720) -> float:
    model = CellMotorModel(cells_params(vanes, sealing_angle=sealing))
    pitch = 2 * math.pi / vanes
    angles = (np.arange(samples) + 0.5) * pitch / samples
    return float(np.mean([model.blow_by(phi) for phi in angles]))


def plot_blow_by(path: Path) -> list[tuple]:
    fig = Figure(figsize=(7, 3.6))
    ax = fig.subplots()
    rows = []
    for vanes in range(3, 17):
        model = CellMotorModel(cells_params(vanes))
        angles = np.radians(np.arange(0.25, 360.0, 0.5))
        bridged = np.array([model.blow_by(phi) for phi in angles])
        ax.scatter(np.degrees(angles[bridged]), np.full(bridged.sum(), vanes), s=1.5,
                   color='tab:red')
        rows.append((vanes, float(bridged.mean())))
    ax.set_xlim(0, 360)
    ax.set_yticks(range(3, 17))
    ax.set_xlabel('rotor angle phi [deg]')
    ax.set_ylabel('vanes N')
    ax.set_title('blow-by (a cell open to both ports), sealing angle 30 deg: red', fontsize=9)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, metadata=SVG_METADATA)
    return rows


def plot_geometry(path: Path, vanes: int = 8) -> None:
    params = cells_params(vanes)
    model = CellMotorModel(params)
    b, e, r = params.body_radius, params.eccentricity, params.rotor_radius
    scale = 1e3
    fig = Figure(figsize=(6, 6))
    ax = fig.subplots()
    a_end, b_start = params.port_arcs
    # theta is measured at the rotor centre from the widest gap; drawn with the widest gap
    # to the right (theta = 0 along +x) and the rotor centre at the origin: the stator's
    # centre is at (e, 0).
    ax.add_patch(Circle((e * scale, 0), b * scale, fill=False, lw=1.5))
    ax.add_patch(Circle((0, 0), r * scale, color='0.85'))
    for start, end, colour, name in ((-180.0, math.degrees(a_end), 'tab:blue', 'port A'),
                                     (math.degrees(b_start), 180.0, 'tab:orange', 'port B')):
        ax.add_patch(Wedge((e * scale, 0), (b + 0.0015) * scale, start, end,
                           width=1.2, color=colour, label=name))
    pitch = 2 * math.pi / vanes
    for k in range(vanes):
        theta = k * pitch
        x = e * math.cos(theta) + math.sqrt(b * b - (e * math.sin(theta)) ** 2)
        ax.plot([r * scale * math.cos(theta), x * scale * math.cos(theta)],
                [r * scale * math.sin(theta), x * scale * math.sin(theta)], color='k', lw=2)
        mid = theta + pitch / 2
        radius = (r + 0.5 * (e * math.cos(mid) + b - r)) * scale
        ax.text(radius * math.cos(mid) * 1.02, radius * math.sin(mid) * 1.02, f'{k}',
                ha='center', va='center', fontsize=8, color='tab:green')
    _, _, labels = model.topology(0.0)
    ax.plot([-r * scale, -b * scale + e * scale], [0, 0], color='tab:red', lw=1)
    ax.annotate('contact line (theta = +-180 deg)', (-(r * scale), 0), (-40, -44),
                fontsize=8, arrowprops={'arrowstyle': '->'})
    ax.annotate('widest gap (theta = 0)', ((b + e) * scale, 0), (18, 40), fontsize=8,
                arrowprops={'arrowstyle': '->'})
    trapped = [k for k in range(vanes) if labels[k] >= 2]
    ax.set_title(f'N = {vanes}, phi = 0: vane k at theta_k = phi + k 360/N deg; cells '
                 f'(green) between vanes k and k+1;\nport A up to -alpha, port B from +alpha '
                 f'(alpha = 30 deg); trapped now: {trapped or "none"}', fontsize=8)
    ax.set_aspect('equal')
    ax.set_xlim(-45, 50)
    ax.set_ylim(-45, 45)
    ax.set_xlabel('mm')
    ax.legend(loc='lower right', fontsize=8)
    fig.tight_layout()
    fig.savefig(path, metadata=SVG_METADATA)


def plot_trapped(path: Path) -> float:
    params = cells_params(8, port_a_end=-math.pi / 2, port_b_start=math.pi / 2)
    result = simulate(params, COMMAND, 1.0)
    fig = Figure(figsize=(7, 3.6))
    ax = fig.subplots()
    last = result['phi'] >= result['phi'][-1] - 2 * math.pi
    theta = np.degrees((result['phi'][last] + math.pi) % (2 * math.pi) - math.pi)
    order = np.argsort(theta)
    ax.plot(theta[order], result['p_cell_0'][last][order] / 1e3, label='cell 0')
    ax.axvspan(-90, 45, color='0.9', label='trapped (trailing vane -90 ... +45 deg)')
    ax.set_xlabel("angle of cell 0's trailing vane [deg]")
    ax.set_ylabel('pressure [kPa, absolute]')
    ax.set_title('N = 8, ports ending at -90 and starting at +90 deg: a cell over a '
                 'revolution', fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, metadata=SVG_METADATA)
    return float(summarize(result)['mean_speed'])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--output', default='out/bench/cells.csv')
    parser.add_argument('--repeat', type=int, default=3)
    parser.add_argument('--figures', default='docs/img')
    args = parser.parse_args()
    print(f'{machine()}; {load_average()} at the start')
    figures = Path(args.figures)
    figures.mkdir(parents=True, exist_ok=True)
    plot_geometry(figures / 'cells_geometry.svg')
    shares = plot_blow_by(figures / 'cells_blow_by.svg')
    print_table(['N', 'blow-by share of angles'], [(str(n), f'{s:.1%}') for n, s in shares])
    print(f'trapped-cell run: mean speed {plot_trapped(figures / "cells_trapped.svg"):.2f} '
          'rad/s')
    compared = comparison_rows()
    print_table(['N', 'model', 'speed rad/s', 'p_a kPa', 'p_b kPa', 'torque p-p N m',
                 'air g/s'],
                [(str(r[0]), r[1], f'{r[2]:.2f}', f'{r[3] / 1e3:.1f}', f'{r[4] / 1e3:.1f}',
                  f'{r[5]:.3f}', f'{r[6] * 1e3:.3f}') for r in compared])
    offline = offline_rows(args.repeat)
    print_table(['N', 'solver', 'lumped CPU s/s', 'cells CPU s/s', 'cells / lumped'],
                [(str(r[0]), r[1], f'{r[2]:.4f}', f'{r[3]:.4f}', f'{r[4]:.2f}')
                 for r in offline])
    print(f'{load_average()} at the end')
    write_table_csv(args.output, ('vanes', 'solver', 'lumped_cpu_s_per_s',
                                  'cells_cpu_s_per_s', 'ratio'), offline)


if __name__ == '__main__':
    main()
