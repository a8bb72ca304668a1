"""Command line of the offline simulator: ``python -m airmotor_sim <command>``."""

from __future__ import annotations

import argparse
import math
import sys
from typing import Sequence

from airmotor_sim.model import ValveCommand
from airmotor_sim.node_config import NODE_SPECS
from airmotor_sim.params import MotorParams, ParameterError, parse_value, read_params_file
from airmotor_sim.simulate import SolverConfig, format_summary, simulate, summarize, write_csv

#: Parameters of motor_node that may share a params file with the model parameters:
#: the node's own (:data:`~airmotor_sim.node_config.NODE_SPECS`) and ROS's use_sim_time.
NODE_PARAMETER_NAMES = frozenset(NODE_SPECS) | {'use_sim_time'}


def load_params(params_file: str | None, overrides: Sequence[str]) -> MotorParams:
    """Build the model parameters from an optional YAML file and NAME=VALUE overrides.

    Parameters
    ----------
    params_file : str or None
        A ROS 2 params file or flat YAML mapping; None for the defaults.
    overrides : sequence of str
        ``NAME=VALUE`` items, VALUE parsed as YAML; they win over the file.

    Returns
    -------
    MotorParams
        Validated parameters.

    Raises
    ------
    ParameterError
        For a bad file, an unknown name, a malformed override or a bad value.
    """
    values = read_params_file(params_file) if params_file else {}
    for item in overrides:
        name, sep, text = item.partition('=')
        if not sep or not name:
            raise ParameterError('--set', item, 'must have the form NAME=VALUE')
        values[name.strip()] = parse_value(text)
    return MotorParams.from_mapping(values, allowed_extra=NODE_PARAMETER_NAMES)


def _finite(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f'{text!r} is not a finite number')
    return value


def _positive(text: str) -> float:
    value = _finite(text)
    if value <= 0.0:
        raise argparse.ArgumentTypeError(f'{text!r} must be > 0')
    return value


def add_model_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--params``, ``--set``, the inputs and the solver options to a sub-command."""
    parser.add_argument('--params', metavar='FILE.yaml',
                        help='parameter file (ROS 2 params file or flat mapping)')
    parser.add_argument('--set', dest='overrides', action='append', default=[],
                        metavar='NAME=VALUE', help='override one parameter (repeatable)')
    parser.add_argument('--duration', type=_positive, required=True, metavar='S',
                        help='simulated time in s')
    parser.add_argument('--valve-a', type=_finite, default=0.0, metavar='X',
                        help='spool displacement of valve A in m (>0 supply, <0 exhaust)')
    parser.add_argument('--valve-b', type=_finite, default=0.0, metavar='X',
                        help='spool displacement of valve B in m (>0 supply, <0 exhaust)')
    parser.add_argument('--load-torque', type=_finite, default=0.0, metavar='M',
                        help='external load torque in N m (positive in +phi direction)')
    parser.add_argument('--max-step', type=_positive, default=1e-4, metavar='S',
                        help='largest integration step in s (default 1e-4)')
    parser.add_argument('--sample-interval', type=_positive, default=1e-3, metavar='S',
                        help='output sample interval in s (default 1e-3)')


def _run_simulate(args: argparse.Namespace) -> int:
    params = load_params(args.params, args.overrides)
    command = ValveCommand(args.valve_a, args.valve_b, args.load_torque)
    result = simulate(params, command, args.duration,
                      SolverConfig(args.max_step, args.sample_interval))
    if args.output:
        write_csv(result, args.output)
        print(f'wrote {args.output}')
    if args.plot:
        from airmotor_sim.plotting import plot_run
        plot_run(result, args.plot)
        print(f'wrote {args.plot}')
    print(f'N = {params.vanes}, {params.vane_transition} vane transition, '
          f'{args.duration:g} s; over the second half:')
    print(format_summary(summarize(result)))
    return 0


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser with every sub-command."""
    parser = argparse.ArgumentParser(
        prog='python -m airmotor_sim',
        description='Offline tools of the N-vane air motor simulator.')
    commands = parser.add_subparsers(dest='command', required=True)
    sim = commands.add_parser('simulate', help='simulate with constant inputs',
                              description='Simulate the motor from rest with constant valve '
                                          'and load inputs; print a summary.')
    add_model_arguments(sim)
    sim.add_argument('--output', metavar='run.csv', help='write the samples as CSV')
    sim.add_argument('--plot', metavar='run.png', help='write pressures, volumes and speed')
    sim.set_defaults(run=_run_simulate)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit code (0 ok, 2 bad input)."""
    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except (ParameterError, ValueError) as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
