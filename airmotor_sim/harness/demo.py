"""Closed-loop demo: motor_node and speed_controller over DDS, a setpoint sequence.

``python -m airmotor_sim.harness.demo`` (what ``make demo`` runs) starts the installed
``motor_node`` and ``speed_controller`` executables with the shipped params files, as
``ros2 run`` would, publishes the setpoints 0 -> 40 -> -20 -> 0 rad/s, records
joint_states, prints what was reached in each phase and the motor node's own figures
from ``/diagnostics``, and stops both nodes with SIGINT. With ``--record DIR`` the
installed ``record`` executable writes every default topic into the rosbag2 bag DIR
meanwhile; the demo then prints the bag's summary and, with ``--plot FIG.png``, plots it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Sequence

import numpy as np
import rclpy
from rclpy.context import Context

from airmotor_sim.evaluation.metrics import mean_speed, rest_figures, step_figures
from airmotor_sim.evaluation.runners import ClosedLoopResult
from airmotor_sim.evaluation.scenario import Event, Scenario
from airmotor_sim.harness.processes import NodeProcess
from airmotor_sim.harness.dds_loop import run_scenario
from airmotor_sim.recording.bag import BagExistsError, prepare_output
from airmotor_sim.recording.runs import format_run_summary, load_run, plot_overview

#: (start time in s, setpoint in rad/s) of each phase; the last lasts until DURATION.
SETPOINT_STEPS = ((0.0, 0.0), (1.0, 40.0), (3.5, -20.0), (6.0, 0.0))
DURATION = 8.0


def demo_scenario() -> Scenario:
    """Return the setpoint sequence of the demo as a scenario."""
    return Scenario(DURATION, tuple(Event(start, setpoint=target) for start, target in SETPOINT_STEPS))


def phase_table(run: ClosedLoopResult, phases: Sequence[tuple[float, float]],
                duration: float) -> list[str]:
    """Return the lines of the table of what each phase reached.

    Parameters
    ----------
    run : ClosedLoopResult
        The recording.
    phases : sequence of (float, float)
        Start time (s) and setpoint (rad/s) of each phase.
    duration : float
        End of the last phase, s.

    Returns
    -------
    list of str
        Header and one line per phase: the mean speed over the last half second, its
        error, the time to settle within 2 % and the overshoot (pitch-averaged speed),
        the speed ripple, and the mean valve opening; at setpoint 0 the largest |speed|
        after the first second instead of settling and overshoot.
    """
    header = (f"{'phase':>5}  {'from s':>6}  {'setpoint':>8}  {'reached':>8}  {'error %':>7}  "
              f"{'settled s':>9}  {'overshoot %':>11}  {'ripple':>6}  {'u mm':>6}")
    lines = [header, '-' * len(header)]
    ends = [start for start, _ in phases[1:]] + [duration]
    previous = 0.0
    for number, ((start, target), end) in enumerate(zip(phases, ends), 1):
        reached = mean_speed(run, end - 0.5, end)
        tail = (run.t >= end - 0.5) & (run.t < end)
        opening = 1000.0 * float(np.mean(run.u[tail]))
        ripple = float(np.ptp(run.omega[tail]))
        if target == 0.0:
            rest = rest_figures(run, min(start + 1.0, end - 0.5), end)
            error, settled, overshoot = '', f'|w|<={rest.peak_speed:.2f}', ''
        else:
            step = step_figures(run, start, end, previous, target, hold=0.5)
            error = f'{step.steady_state_error:+.2f}'
            settled = f'{step.settling_time:.3f}' if np.isfinite(step.settling_time) else 'no'
            overshoot = f'{step.overshoot:.1f}'
        lines.append(f'{number:>5}  {start:>6.1f}  {target:>8.1f}  {reached:>8.2f}  {error:>7}  '
                     f'{settled:>9}  {overshoot:>11}  {ripple:>6.2f}  {opening:>6.3f}')
        previous = target
    return lines


def main(args: Sequence[str] | None = None) -> int:
    """Run the demo; return 0, or 1 if the loop did not come up."""
    parser = argparse.ArgumentParser(prog='python -m airmotor_sim.harness.demo',
                                     description=__doc__.splitlines()[0])
    parser.add_argument('--vanes', type=int, default=8, help='number of vanes N (default 8)')
    parser.add_argument('--record', metavar='DIR',
                        help='record the run with the installed record executable into the '
                             'rosbag2 bag DIR (an old bag there is replaced), then print '
                             'its summary')
    parser.add_argument('--plot', metavar='FIG.png', help='with --record: plot the bag')
    options = parser.parse_args(args)
    if options.plot and not options.record:
        parser.error('--plot needs --record')
    scenario = demo_scenario()
    print(f'starting motor_node (N = {options.vanes}) and speed_controller; setpoints '
          + ' -> '.join(f'{target:g}' for _, target in SETPOINT_STEPS) + ' rad/s '
          f'over {DURATION:g} s' + (f'; recording into {options.record}'
                                    if options.record else ''))
    recorder = None
    if options.record:
        try:
            prepare_output(Path(options.record), overwrite=True)
        except BagExistsError as exc:
            print(f'error: {exc}', file=sys.stderr)
            return 2
        # Started before the nodes, so that its subscriptions are up when they publish.
        recorder = NodeProcess('record', args=['-o', options.record])
    context = Context()
    rclpy.init(context=context)
    try:
        run, diagnostics = run_scenario(context, scenario, vanes=options.vanes,
                                        recorder=recorder)
    except RuntimeError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    finally:
        rclpy.shutdown(context=context)
        recorded = recorder.stop() if recorder is not None else None
    print('\n'.join(phase_table(run, SETPOINT_STEPS, DURATION)))
    print('speeds in rad/s; reached = mean over the last 0.5 s of the phase; settled = time '
          'to stay within 2 % (speed averaged over one vane pitch); ripple = peak-to-peak '
          'over the last 0.5 s; u = mean valve opening')
    if diagnostics:
        print('motor_node reports: physics {} Hz, publish {} Hz, late ticks {}, dropped time '
              '{} s, air supplied {} kg'.format(
                  *(diagnostics.get(key, '?') for key in (
                      'physics rate [Hz]', 'publish rate [Hz]', 'late ticks',
                      'dropped time [s]', 'air supplied [kg]'))))
    if recorded is not None:
        code, output = recorded
        if code != 0:
            print(f'error: record stopped with exit code {code}:\n{output}', file=sys.stderr)
            return 1
        bag = load_run(options.record)
        if options.plot:
            plot_overview(bag, options.plot,
                          title=f'closed-loop demo, N = {options.vanes}: {options.record}')
            print(f'wrote {options.plot}')
        print(format_run_summary(bag))
    return 0


if __name__ == '__main__':
    sys.exit(main())
