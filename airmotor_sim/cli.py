"""Command line of the offline simulator: ``python -m airmotor_sim <command>``."""

from __future__ import annotations

import argparse
import math
import sys
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Iterator, Sequence

from airmotor_sim.config_schema import (
    ParameterError,
    merge_params_files,
    parse_value,
    shipped_config,
)
from airmotor_sim.driver.motor_parameters import MotorNodeParameters
from airmotor_sim.offline.simulate import (
    METHODS,
    SolverConfig,
    format_summary,
    simulate,
    summarize,
    write_run,
)
from airmotor_sim.physics.integrators import NonFiniteStateError
from airmotor_sim.physics.model import ValveCommand
from airmotor_sim.physics.params import MotorParams

if TYPE_CHECKING:
    from airmotor_sim.recording.runs import Run


def load_params(params_files: str | Path | Sequence[str | Path] | None,
                overrides: Sequence[str]) -> MotorParams:
    """Build the model parameters from YAML files and NAME=VALUE overrides.

    Parameters
    ----------
    params_files : str, Path, sequence of them, or None
        One params file of motor_node (ROS 2 params file or flat YAML mapping) or
        several, merged as ROS merges repeated ``--params-file`` (later files override
        earlier ones, per parameter: :func:`~airmotor_sim.config_schema.merge_params_files`),
        of which the model's parameters are read; None or none for the defaults.
    overrides : sequence of str
        ``NAME=VALUE`` items, VALUE typed as ROS types ``-p NAME:=VALUE``; they win
        over the files.

    Returns
    -------
    MotorParams
        The model parameters.

    Raises
    ------
    ParameterError
        For a bad file, an unknown name, a malformed override or a bad value.
    """
    files = [params_files] if isinstance(params_files, (str, Path)) else list(params_files or ())
    values = merge_params_files(files)
    for item in overrides:
        name, sep, text = item.partition('=')
        if not sep or not name:
            raise ParameterError('--set', item, 'must have the form NAME=VALUE')
        values[name.strip()] = parse_value(text)
    return MotorNodeParameters.model_from_mapping(values)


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


def _add_workers_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--workers', type=int, default=None, metavar='N',
                        help='worker threads (default: number of CPUs)')


def _add_params_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--params', action='append', default=[], metavar='FILE.yaml',
                        help='parameter file (ROS 2 params file or flat mapping); '
                             'repeatable, later files override earlier ones as with '
                             'ROS\'s --params-file')
    parser.add_argument('--set', dest='overrides', action='append', default=[],
                        metavar='NAME=VALUE', help='override one parameter (repeatable)')


def add_model_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--params``, ``--set``, the inputs and the solver options to a sub-command."""
    _add_params_arguments(parser)
    parser.add_argument('--duration', type=_positive, required=True, metavar='S',
                        help='simulated time in s')
    parser.add_argument('--valve-a', type=_finite, default=0.0, metavar='X',
                        help='spool displacement of valve A in m (>0 supply, <0 exhaust)')
    parser.add_argument('--valve-b', type=_finite, default=0.0, metavar='X',
                        help='spool displacement of valve B in m (>0 supply, <0 exhaust)')
    parser.add_argument('--load-torque', type=_finite, default=0.0, metavar='M',
                        help='external load torque in N m (positive in +phi direction)')
    parser.add_argument('--method', choices=METHODS, default=SolverConfig.method,
                        help=f'integrator: {METHODS[0]} (default) controls its error to '
                             '--rtol/--atol; rk4 is motor_node\'s, steps of --max-step')
    parser.add_argument('--rtol', type=_positive, default=SolverConfig.rtol, metavar='R',
                        help=f'relative tolerance (default {SolverConfig.rtol:g})')
    parser.add_argument('--atol', type=_positive, default=SolverConfig.atol, metavar='A',
                        help='absolute tolerance as a fraction of each state\'s scale: 1 rad, '
                             '100 rad/s, supply pressure, chamber gas mass at supply '
                             f'(default {SolverConfig.atol:g})')
    parser.add_argument('--max-step', type=_positive, default=SolverConfig.max_step,
                        metavar='S', help='largest integration step in s, the step of rk4 '
                                          f'(default {SolverConfig.max_step:g})')
    parser.add_argument('--sample-interval', type=_positive,
                        default=SolverConfig.sample_interval, metavar='S',
                        help=f'output sample interval in s (default '
                             f'{SolverConfig.sample_interval:g})')


def _check_outputs(args: argparse.Namespace) -> None:
    """Refuse, before any work, an output path that cannot be written: one under a
    file, or a directory where a file goes (or the reverse for a directory output)."""
    directory = getattr(args, 'output_is_directory', False)
    for option in ('--output', '--plot'):
        path = getattr(args, option[2:], None)
        if not path:
            continue
        target = Path(path)
        if target.exists() and target.is_dir() != (directory and option == '--output'):
            kind = 'a directory' if target.is_dir() else 'a file'
            raise ParameterError(option, path, f'cannot be written: it is {kind}')
        ancestor = next(parent for parent in target.parents if parent.exists())
        if not ancestor.is_dir():
            raise ParameterError(option, path, f"cannot be written: '{ancestor}' is a file")


@contextmanager
def _writing(option: str, path: str) -> Iterator[None]:
    """Turn an OSError of the block, which writes ``path`` (given with ``option``), into
    the ParameterError that names them: one line and exit code 2, not a traceback."""
    try:
        yield
    except OSError as exc:
        where = f" ('{exc.filename}')" if exc.filename and str(exc.filename) != path else ''
        raise ParameterError(option, path,
                             f'cannot be written: {exc.strerror or exc}{where}') from None


def _solver(args: argparse.Namespace) -> SolverConfig:
    return SolverConfig(args.method, args.rtol, args.atol, args.max_step, args.sample_interval)


def _run_simulate(args: argparse.Namespace) -> int:
    params = load_params(args.params, args.overrides)
    command = ValveCommand(args.valve_a, args.valve_b, args.load_torque)
    result = simulate(params, command, args.duration, _solver(args))
    if args.output:
        with _writing('--output', args.output):
            write_run(result, args.output)
        print(f'wrote {args.output}')
    if args.plot:
        from airmotor_sim.offline.plotting import plot_run
        with _writing('--plot', args.plot):
            plot_run(result, args.plot)
        print(f'wrote {args.plot}')
    print(f'N = {params.vanes}, {params.vane_transition} vane transition, '
          f'{args.duration:g} s; over the second half:')
    print(format_summary(summarize(result)))
    return 0


def _load_window(args: argparse.Namespace) -> Run:
    from airmotor_sim.recording.runs import load_run
    return load_run(args.run_path).window(args.start, args.end)


def _run_plot(args: argparse.Namespace) -> int:
    from airmotor_sim.recording.runs import plot_overview
    run = _load_window(args)
    with _writing('--output', args.output):
        plot_overview(run, args.output)
    print(f'wrote {args.output}')
    return 0


def _run_summary(args: argparse.Namespace) -> int:
    from airmotor_sim.recording.runs import format_run_summary
    print(format_run_summary(_load_window(args)))
    return 0


def _add_run_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('run_path', metavar='RUN', help='bag directory or CSV from simulate')
    parser.add_argument('--start', type=_finite, metavar='S',
                        help='from this time in s after the start of the run')
    parser.add_argument('--end', type=_finite, metavar='S',
                        help='up to this time in s after the start of the run')


def _parse_axis(item: str) -> tuple[str, list]:
    name, sep, text = item.partition('=')
    values = [parse_value(v) for v in text.split(',') if v.strip()]
    if not sep or not name or not values:
        raise ParameterError('--vary', item, 'must have the form NAME=V1,V2,...')
    return name.strip(), values


def _run_sweep(args: argparse.Namespace) -> int:
    import time

    from airmotor_sim.offline.batch import SUMMARY_COLUMNS, sweep_rows
    from airmotor_sim.offline.tables import write_table_csv

    base = load_params(args.params, args.overrides)
    axes = dict(_parse_axis(item) for item in args.vary)
    start = time.perf_counter()
    rows = sweep_rows(base, ValveCommand(args.valve_a, args.valve_b, args.load_torque), axes,
                      args.duration, _solver(args), args.workers)
    # Every case is checked before the first row comes: a bad value leaves no file.
    first = next(rows)
    motors = 1

    def counted() -> Iterator[list]:
        nonlocal motors
        yield first
        for row in rows:
            motors += 1
            yield row

    with _writing('--output', args.output):
        path = write_table_csv(args.output, [*axes, *SUMMARY_COLUMNS], counted())
    wall = time.perf_counter() - start
    print(f'{motors} motors x {args.duration:g} s simulated in {wall:.2f} s '
          f'({motors * args.duration / wall:.1f} motor-seconds per second); wrote {path}')
    return 0


def _harmonics_list(text: str) -> list[int]:
    try:
        values = [int(item) for item in text.split(',')]
    except ValueError:
        values = []
    if not values or any(v < 1 for v in values):
        raise argparse.ArgumentTypeError(
            f'{text!r} must be a comma-separated list of integers >= 1, e.g. 1,3,10,30')
    return values


def _run_compare(args: argparse.Namespace) -> int:
    from airmotor_sim.offline.compare import (
        compare_models,
        format_comparison,
        write_comparison_csv,
    )
    params = load_params(args.params, args.overrides)
    command = ValveCommand(args.valve_a, args.valve_b, args.load_torque)
    comparison = compare_models(params, command, args.duration, args.harmonics,
                                _solver(args))
    if args.output:
        with _writing('--output', args.output):
            write_comparison_csv(comparison, args.output)
        print(f'wrote {args.output}')
    if args.plot:
        from airmotor_sim.offline.plotting import plot_comparison
        with _writing('--plot', args.plot):
            plot_comparison(comparison, args.plot)
        print(f'wrote {args.plot}')
    print(f'N = {params.vanes}, exact model with {params.vane_transition} vane transition '
          f'against the Fourier series (5.1)-(5.4), {args.duration:g} s; '
          f'exact mean speed {comparison.rows[0].mean_speed_exact:.3f} rad/s')
    print(format_comparison(comparison))
    return 0


def _pressure_list(text: str) -> list[float]:
    try:
        values = [float(item) for item in text.split(',')]
    except ValueError:
        values = []
    if not values or not all(math.isfinite(v) and v > 0.0 for v in values):
        raise argparse.ArgumentTypeError(
            f'{text!r} must be a comma-separated list of absolute pressures in Pa > 0, '
            'e.g. 400000,600000')
    return values


def _count(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not an integer') from None


class _ProgressLine:
    """Reports runs done on stderr, once a second after the first second."""

    def __init__(self, label: str) -> None:
        import time
        self.label = label
        self.clock = time.monotonic
        self.start = self.last = self.clock()
        self.shown = False

    def __call__(self, done: int, planned: int) -> None:
        now = self.clock()
        if now - self.start >= 1.0 and now - self.last >= 1.0:
            self.last = now
            self.shown = True
            print(f'{self.label}: {done}/{planned} runs, {now - self.start:.0f} s',
                  file=sys.stderr, flush=True)


def _run_characteristics(args: argparse.Namespace) -> int:
    import time

    from airmotor_sim.characteristics.measure import measure_characteristics
    from airmotor_sim.characteristics.report import (
        format_summary_table,
        plot_characteristics,
        write_tables,
    )
    from airmotor_sim.characteristics.units import normal_density
    params = load_params(args.params, args.overrides)
    start = time.perf_counter()
    curves = measure_characteristics(params, args.supply_pressure, args.opening, args.points,
                                     workers=args.workers,
                                     progress=_ProgressLine('characteristics'))
    wall = time.perf_counter() - start
    with _writing('--output', args.output):
        written = write_tables(curves, args.output)
        written.append(Path(args.output) / 'characteristics.png')
        plot_characteristics(curves, written[-1])
    print(f'N = {params.vanes}, valve A on supply and B on exhaust at '
          f'{curves[0].opening * 1e3:g} mm; {len(curves)} supply pressures x '
          f'{args.points} load points measured in {wall:.1f} s')
    print(format_summary_table(curves))
    print(f'normal litres: ANR, 20 C and 1.01325 bar (density '
          f'{normal_density(params.gas_constant):.4f} kg/m^3); efficiency: shaft power over '
          f'the isentropic expansion power of the air consumed, from the supply to the '
          f'exhaust pressure at the supply temperature')
    print('wrote ' + ', '.join(str(path) for path in written))
    return 0


def _default_file(name: str, option: str) -> str:
    """Return the shipped config/``name``, the default of the command-line ``option``, or
    raise the ParameterError that asks for the option when the package is not installed."""
    try:
        return str(shipped_config(name))
    except (LookupError, OSError):
        raise ParameterError(option, None, f'not given, and the shipped config/{name} was '
                             'not found (is the package installed and sourced?): give '
                             f'{option} FILE') from None


def _run_benchmark_controller(args: argparse.Namespace) -> int:
    from airmotor_sim.control.speed_loop import ControllerConfig
    from airmotor_sim.driver.node_config import NodeConfig, node_parameters
    from airmotor_sim.evaluation.controller_benchmark import (
        BENCHMARK_SCENARIO,
        COLUMNS,
        benchmark_figures,
        figure_rows,
    )
    from airmotor_sim.evaluation.runners import run_driver_loop
    from airmotor_sim.offline.tables import print_table, write_table_csv
    params_files = args.params or [_default_file('motor_realistic.yaml', '--params')]
    sensors_file = args.sensors or _default_file('sensors_realistic.yaml', '--sensors')
    params = load_params(params_files, args.set)
    sensors = NodeConfig.from_mapping(node_parameters(*params_files, sensors_file))
    controller = ControllerConfig.from_mapping(
        merge_params_files(args.controller, node_name='speed_controller'))
    cases = [(f'sensor models of {Path(sensors_file).name}', sensors),
             ('ideal sensors (every sensor model off)',
              NodeConfig.from_mapping(node_parameters(*params_files)))]
    csv_rows = []
    for label, node in cases:
        rows = figure_rows(benchmark_figures(
            run_driver_loop(params, node, controller, BENCHMARK_SCENARIO)))
        print(f"{' + '.join(Path(f).name for f in params_files)}, {label}:")
        print_table(COLUMNS, rows)
        csv_rows += [(label, *row) for row in rows]
    if args.output:
        with _writing('--output', args.output):
            path = write_table_csv(args.output, ('case', *COLUMNS), csv_rows)
        print(f'wrote {path}')
    return 0


def _run_calibrate_recording(args: argparse.Namespace) -> int:
    from airmotor_sim.characteristics.identify import identify, recording_from_run
    from airmotor_sim.characteristics.recording_report import (
        format_estimates,
        plot_fit,
        summary_lines,
        write_params,
        write_report,
    )
    from airmotor_sim.driver.node_config import NodeConfig, node_parameters
    from airmotor_sim.recording.runs import load_run
    if not Path(args.recording).is_dir():
        raise ParameterError('--recording', args.recording, 'is not a bag directory')
    base_files = args.base or [_default_file('motor.yaml', '--base')]
    base = load_params(base_files, [])
    node = NodeConfig.from_mapping(node_parameters(*base_files))
    recording = recording_from_run(load_run(args.recording), base, node.command_timeout)
    result = identify(recording, base, progress=lambda line: print(line, file=sys.stderr))
    output = Path(args.output)
    with _writing('--output', args.output):
        path = write_params(result, output, (args.recording, ' + '.join(base_files)),
                            node_parameters(*base_files))
        figure = plot_fit(result, recording, output.with_suffix('.png'))
        report = write_report(result, recording, output.with_suffix('.md'), path, figure)
    print(f'calibrated from the recording {args.recording}:')
    print('\n'.join(format_estimates(result) + summary_lines(result)))
    print(f'wrote {path}, {report}, {figure}')
    return 0


def _run_calibrate(args: argparse.Namespace) -> int:
    import time

    if args.recording:
        return _run_calibrate_recording(args)

    from airmotor_sim.characteristics.calibrate import calibrate
    from airmotor_sim.characteristics.datasheet import read_datasheet
    from airmotor_sim.characteristics.report import (
        format_changes,
        format_checks,
        format_residuals,
        write_params_file,
    )
    from airmotor_sim.driver.node_config import node_parameters
    base_files = args.base or [_default_file('motor_realistic.yaml', '--base')]
    base_file = ' + '.join(base_files)
    base = load_params(base_files, [])
    sheet = read_datasheet(args.datasheet, base)
    start = time.perf_counter()
    result = calibrate(sheet, base, workers=args.workers,
                       allow_implausible=args.allow_implausible,
                       progress=lambda line: print(line, file=sys.stderr, flush=True))
    wall = time.perf_counter() - start
    with _writing('--output', args.output):
        path = write_params_file(result, sheet, args.output, (args.datasheet, base_file),
                                 node_parameters(*base_files))
    print(f'calibrated {args.datasheet} from {base_file} in {wall:.1f} s '
          f'({result.evaluations} parameter sets measured, {result.stopped}); valves at '
          f'full opening:')
    print('\n'.join(format_residuals(result)))
    print('changed (base -> calibrated):')
    print('\n'.join('  ' + line for line in format_changes(result)))
    print('plausibility:')
    print('\n'.join('  ' + line for line in format_checks(result)))
    print(f'wrote {path}; run it with\n  ros2 run airmotor_sim motor_node --ros-args '
          f'--params-file {path}')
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
    sim.add_argument('--output', metavar='run.csv',
                     help='write the samples: as NumPy arrays, one per column, every bit '
                          'kept, to a name ending in .npz; else as CSV (15 significant '
                          'digits)')
    sim.add_argument('--plot', metavar='run.png', help='write pressures, volumes and speed')
    sim.set_defaults(run=_run_simulate)
    plot = commands.add_parser('plot', help='plot a recorded or simulated run',
                               description='Plot speed and setpoint, chamber pressures and '
                                           'valve commands of a run against time.')
    _add_run_arguments(plot)
    plot.add_argument('--output', required=True, metavar='FIG.png', help='PNG to write')
    plot.set_defaults(run=_run_plot)
    summary = commands.add_parser('summary', help='summarise a recorded or simulated run',
                                  description='Print topic counts and rates, speed '
                                              'statistics and air consumption of a run.')
    _add_run_arguments(summary)
    summary.set_defaults(run=_run_summary)
    sweep = commands.add_parser(
        'sweep', help='simulate a grid of motors and summarise each',
        description='Simulate every combination of the --vary values from rest and write '
                    'one CSV row per motor: mean speed, mean torque, air consumption, mean '
                    'pressures and ripple over the second half of the run.')
    add_model_arguments(sweep)
    sweep.add_argument('--vary', action='append', default=[], metavar='NAME=V1,V2,...',
                       help='values of a parameter or of valve_a, valve_b, load_torque '
                            '(repeatable; the grid is their product)')
    sweep.add_argument('--output', default='sweep.csv', metavar='sweep.csv',
                       help='CSV file to write (default sweep.csv)')
    _add_workers_argument(sweep)
    sweep.set_defaults(run=_run_sweep)
    cmp = commands.add_parser(
        'compare', help='compare the Fourier volume model with the exact one',
        description='Static error of the Fourier series of V_a and dV_a/dphi and dynamic '
                    'error of a simulation with volume_model=fourier against the exact '
                    'model, for each number of harmonics (paper Section V).')
    add_model_arguments(cmp)
    cmp.add_argument('--harmonics', type=_harmonics_list, default=[1, 3, 10, 30],
                     metavar='H,H,...', help='numbers of harmonics (default 1,3,10,30)')
    cmp.add_argument('--output', metavar='compare.csv', help='write the table as CSV')
    cmp.add_argument('--plot', metavar='compare.png',
                     help='write exact and approximate volumes, pressures and speed')
    cmp.set_defaults(run=_run_compare)
    chars = commands.add_parser(
        'characteristics', help="a motor's catalogue curves and datasheet figures",
        description='Measure torque, power and air consumption against speed at constant '
                    'supply pressures (load points from free speed to stall), the starting '
                    'torque with the rotor held over one vane pitch, and the figures of a '
                    'datasheet; write characteristics.csv, summary.csv and '
                    'characteristics.png (docs/characteristics.md).')
    _add_params_arguments(chars)
    chars.add_argument('--supply-pressure', type=_pressure_list, metavar='P1,P2,...',
                       help='absolute supply pressures in Pa (default: the parameter)')
    chars.add_argument('--opening', type=_finite, metavar='X',
                       help='spool displacement of both valves in m, A on supply and B on '
                            'exhaust (default: max_spool_displacement)')
    chars.add_argument('--points', type=_count, default=20, metavar='K',
                       help='load points per curve, free speed to stall (default 20)')
    chars.add_argument('--output', required=True, metavar='DIR', help='directory to write')
    _add_workers_argument(chars)
    chars.set_defaults(run=_run_characteristics, output_is_directory=True)
    cal = commands.add_parser(
        'calibrate', help="fit the model to a motor's datasheet or to a recording",
        description="Scale a motor of the base's design to a datasheet (size, valves, "
                    'inertia, friction and leakage by their laws), fit it within physical '
                    "bounds until the model reproduces the datasheet's figures within 2 % "
                    'at every pressure it gives, check it against what catalogue motors '
                    'obey, and write a complete motor_node params file '
                    '(docs/characteristics.md). With --recording: fit friction, inertia, '
                    'valves and leakage to a rosbag2 recording of the motor; write the '
                    'params file, a report (.md) and a figure (.png) beside it.')
    source = cal.add_mutually_exclusive_group(required=True)
    source.add_argument('datasheet', metavar='DATASHEET.yaml', nargs='?',
                        help='figures at the rated supply pressure, each with its unit')
    source.add_argument('--recording', metavar='BAG_DIR',
                        help='a rosbag2 bag of the motor: valve commands, joint_states, '
                             'load torque and chamber pressures where recorded (base '
                             'default: the shipped config/motor.yaml)')
    cal.add_argument('--output', required=True, metavar='motor.yaml',
                     help='params file to write')
    cal.add_argument('--base', action='append', default=[], metavar='FILE.yaml',
                     help='params file to start from (default: the shipped '
                          'config/motor_realistic.yaml, with --recording config/motor.yaml); '
                          'repeatable, merged as --params')
    cal.add_argument('--allow-implausible', action='store_true',
                     help='fit within wide bounds and keep a motor that breaks the rules '
                          'catalogue motors obey (reported) instead of refusing it')
    _add_workers_argument(cal)
    cal.set_defaults(run=_run_calibrate)
    bench = commands.add_parser(
        'benchmark-controller', help='the standard speed-controller benchmark',
        description='Run the speed controller on the motor through motor_node\'s driver core '
                    '(offline, simulated clock, deterministic) over speed steps 0 -> 40 -> '
                    '-20 rad/s, a 1 N m load step, a supply drop from 6 to 4 bar and a step '
                    'to 0; print rise time, settling time, overshoot, steady error, IAE, '
                    'ITAE and air used per phase, with the sensor models and with ideal '
                    'sensors (docs/sensors.md).')
    bench.add_argument('--params', action='append', default=[], metavar='FILE.yaml',
                       help='motor params file (default: the shipped '
                            'config/motor_realistic.yaml); repeatable, merged as with '
                            "ROS's --params-file")
    bench.add_argument('--sensors', metavar='FILE.yaml',
                       help="params file of motor_node's sensor models (default: the shipped "
                            'config/sensors_realistic.yaml)')
    bench.add_argument('--controller', action='append', default=[], metavar='FILE.yaml',
                       help='speed_controller params file (default: its built-in defaults); '
                            'repeatable, merged as --params')
    bench.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                       help='override a motor parameter (repeatable)')
    bench.add_argument('--output', metavar='figures.csv', help='write the figures as CSV')
    bench.set_defaults(run=_run_benchmark_controller)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit code (0 ok, 2 bad input).

    Every refused input, unreadable file or unwritable output is one line on stderr
    (a message that spans lines, as a YAML parser's does, is joined into one).
    """
    args = build_parser().parse_args(argv)
    try:
        _check_outputs(args)
        return args.run(args)
    except (ParameterError, ValueError, NonFiniteStateError, OSError) as exc:
        print('error: ' + ' '.join(str(exc).split()), file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
