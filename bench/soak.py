"""The soak of issue 8: 10 simulated minutes of random commands per motor, one table row each.

Random spool displacements (± max_spool_displacement) and load torques (± the stall
torque), each held 10-100 ms, through the node's integrator; see
:mod:`airmotor_sim.offline.soak`. Prints commands, the extremes of the pressures and the speed,
the worst relative mass-balance residual and the wall time.
"""

from __future__ import annotations

import argparse
import time

from airmotor_sim.harness.host import machine
from airmotor_sim.offline.soak import soak
from airmotor_sim.offline.tables import print_table
from airmotor_sim.physics.params import MotorParams


def main() -> None:
    """Run the soak at N = 8 (defaults), 4 and 16 in both vane transitions; print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=600.0,
                        help='simulated seconds per case (default 600)')
    options = parser.parse_args()
    print(machine())
    rows = []
    for vanes in (8, 4, 16):
        for transition in ('paper', 'conservative'):
            start = time.perf_counter()
            report = soak(MotorParams().replace(vanes=vanes, vane_transition=transition),
                          options.duration, seed=vanes)
            wall = time.perf_counter() - start
            rows.append([str(vanes), transition, str(report.commands),
                         f'{report.min_pressure:.0f}', f'{report.max_pressure:.0f}',
                         f'{report.max_speed:.1f}', f'{report.worst_mass_residual:.1e}',
                         str(report.all_finite), f'{wall:.1f}'])
    print_table(['N', 'transition', 'commands', 'min p [Pa]', 'max p [Pa]', 'max |w|',
                 'mass resid.', 'finite', 'wall [s]'], rows)

if __name__ == '__main__':
    main()
