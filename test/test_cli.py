"""The offline command line, end to end in a subprocess."""

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from recording_helpers import talker_messages, write_bag

from airmotor_sim import cli
from airmotor_sim.config_schema import read_params_file, shipped_config
from airmotor_sim.offline.simulate import CSV_COLUMNS, SolverConfig, simulate
from airmotor_sim.physics.model import ValveCommand
from airmotor_sim.physics.params import MotorParams


def run_cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'airmotor_sim', *args], cwd=cwd,
                          capture_output=True, text=True, timeout=120)


def test_simulate_writes_csv_png_and_summary(tmp_path: Path) -> None:
    proc = run_cli('simulate', '--duration', '0.2', '--valve-a', '0.002', '--valve-b', '-0.002',
                   '--set', 'vanes=4', '--output', 'out/run.csv', '--plot', 'out/run.png',
                   cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert 'mean speed' in proc.stdout and 'air consumption' in proc.stdout
    assert 'N = 4' in proc.stdout
    with (tmp_path / 'out/run.csv').open() as stream:
        rows = list(csv.reader(stream))
    assert tuple(rows[0]) == CSV_COLUMNS
    assert len(rows) == 1 + 201
    assert float(rows[-1][0]) == pytest.approx(0.2)
    assert float(rows[-1][2]) > 10.0          # the rotor spins forward
    assert (tmp_path / 'out/run.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_params_file_and_sample_interval(tmp_path: Path) -> None:
    (tmp_path / 'p.yaml').write_text('/**:\n  ros__parameters:\n    vanes: 16\n'
                                     '    physics_rate: 1000.0\n')
    proc = run_cli('simulate', '--params', 'p.yaml', '--duration', '0.05',
                   '--sample-interval', '0.01', '--output', 'r.csv', cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert 'N = 16' in proc.stdout
    assert len((tmp_path / 'r.csv').read_text().splitlines()) == 1 + 6


def test_method_and_tolerances_select_the_solver_of_the_api(tmp_path: Path) -> None:
    """``--method rk4 --max-step S`` is motor_node's integrator; ``--rtol``/``--atol``
    its error estimate's tolerances (the defaults of the offline BS3 are the API's).
    In this process, through cli.main: the subprocess path is the tests' above."""
    assert cli.main(['simulate', '--duration', '0.05', '--valve-a', '0.005', '--valve-b',
                     '-0.005', '--method', 'rk4', '--max-step', '2e-4', '--rtol', '1e-5',
                     '--atol', '1e-5', '--output', str(tmp_path / 'r.csv')]) == 0
    written = np.loadtxt(tmp_path / 'r.csv', delimiter=',', skiprows=1)
    expected = simulate(MotorParams(), ValveCommand(0.005, -0.005), 0.05,
                        SolverConfig(method='rk4', rtol=1e-5, atol=1e-5, max_step=2e-4))
    for i, name in enumerate(CSV_COLUMNS):
        np.testing.assert_allclose(written[:, i], expected[name], rtol=1e-12, atol=1e-12,
                                   err_msg=name)
    default = simulate(MotorParams(), ValveCommand(0.005, -0.005), 0.05)
    assert np.max(np.abs(default['p_a'] - written[:, 3])) > 1e-6     # not the default solver


def test_simulate_writes_npz_with_every_bit_and_other_names_as_csv(tmp_path: Path,
                                                                   capsys) -> None:
    """In this process, through cli.main: the NPZ holds the run's columns exactly, the
    summary and plot commands read it; any other name gets the CSV, as before."""
    args = ['simulate', '--duration', '0.05', '--valve-a', '0.004', '--valve-b', '-0.004']
    assert cli.main(args + ['--output', str(tmp_path / 'r.npz')]) == 0
    expected = simulate(MotorParams(), ValveCommand(0.004, -0.004), 0.05)
    with np.load(tmp_path / 'r.npz') as archive:
        assert sorted(archive.files) == sorted(CSV_COLUMNS)
        for name in CSV_COLUMNS:
            assert np.array_equal(archive[name], expected[name]), name
    assert cli.main(['summary', str(tmp_path / 'r.npz')]) == 0
    assert 'NPZ' in capsys.readouterr().out
    assert cli.main(args + ['--output', str(tmp_path / 'r.dat')]) == 0
    with (tmp_path / 'r.dat').open() as stream:
        assert tuple(next(csv.reader(stream))) == CSV_COLUMNS


@pytest.mark.parametrize('args, message', [
    (['--set', 'vanes=2'], "parameter 'vanes' = 2: must be an integer >= 3"),
    (['--set', 'vanes'], "'--set' = 'vanes': must have the form NAME=VALUE"),
    (['--params', 'missing.yaml'], 'cannot be read'),
    (['--set', 'rotor_radius=0.04'], "parameter 'rotor_radius' = 0.04"),
])
def test_bad_input_gives_one_error_line(tmp_path: Path, args: list, message: str) -> None:
    proc = run_cli('simulate', '--duration', '0.01', *args, cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [f'error: {proc.stderr.strip()[7:]}']
    assert message in proc.stderr
    assert 'Traceback' not in proc.stderr


def test_non_finite_valve_command_is_refused(tmp_path: Path) -> None:
    proc = run_cli('simulate', '--duration', '0.01', '--valve-a', 'nan', cwd=tmp_path)
    assert proc.returncode == 2 and 'not a finite number' in proc.stderr


def test_characteristics_malformed_pressure_list_is_refused(capsys) -> None:
    with pytest.raises(SystemExit) as exit_info:
        cli.main(['characteristics', '--output', 'x', '--supply-pressure', '4e5,abc'])
    assert exit_info.value.code == 2
    assert "must be a comma-separated list of absolute pressures" in capsys.readouterr().err


def _overlay_and_merged(tmp_path: Path) -> tuple[Path, Path, Path]:
    """The shipped realistic motor, an overlay of one value, and the two merged by hand."""
    realistic = shipped_config('motor_realistic.yaml')
    overlay = tmp_path / 'overlay.yaml'
    overlay.write_text('/**:\n  ros__parameters:\n    inertia: 0.002\n')
    merged = tmp_path / 'merged.yaml'
    merged.write_text(yaml.safe_dump({**read_params_file(realistic), 'inertia': 0.002}))
    return realistic, overlay, merged


def test_repeated_params_merge_as_ros_params_files(tmp_path: Path) -> None:
    realistic, overlay, merged = _overlay_and_merged(tmp_path)
    both = cli.load_params([str(realistic), str(overlay)], [])
    assert both == cli.load_params(str(merged), [])
    assert both.inertia == 0.002 and both != MotorParams(inertia=0.002)
    args = ['--duration', '0.05', '--valve-a', '0.004', '--valve-b', '-0.004']
    stacked = run_cli('simulate', '--params', str(realistic), '--params', str(overlay),
                      *args, cwd=tmp_path)
    alone = run_cli('simulate', '--params', str(merged), *args, cwd=tmp_path)
    assert stacked.returncode == 0, stacked.stderr
    assert stacked.stdout == alone.stdout


@pytest.mark.parametrize('command, option', [
    (['simulate', '--duration', '1'], '--params'), (['sweep', '--duration', '1'], '--params'),
    (['compare', '--duration', '1'], '--params'), (['characteristics', '--output', 'd'],
                                                   '--params'),
    (['calibrate', 'sheet.yaml', '--output', 'm.yaml'], '--base'),
    (['benchmark-controller'], '--params'), (['benchmark-controller'], '--controller'),
])
def test_every_params_option_is_repeatable(command: list, option: str) -> None:
    args = cli.build_parser().parse_args([*command, option, 'a.yaml', option, 'b.yaml'])
    assert getattr(args, option[2:]) == ['a.yaml', 'b.yaml']


def test_errors_of_every_command_are_one_line_and_exit_code_2(tmp_path: Path) -> None:
    """A bad output path, a missing input and a bad bag, for every offline command."""
    (tmp_path / 'afile').write_text('x')
    (tmp_path / 'adir').mkdir()
    (tmp_path / 'nobag').mkdir()
    (tmp_path / 'run.csv').write_text('t,omega\n0,0\n1,1\n')
    sheet = str(shipped_config('example_datasheet.yaml'))
    talker = str(write_bag(tmp_path / 'talker', '/topic', 'std_msgs/msg/String',
                           talker_messages()))
    model = ['--duration', '0.01']
    cases = [
        (['simulate', *model, '--output', 'afile/r.csv'], "'afile' is a file"),
        (['simulate', *model, '--output', 'adir'], 'it is a directory'),
        (['simulate', *model, '--output', '/dev/full'], 'No space left on device'),
        (['simulate', *model, '--plot', 'afile/r.png'], "'--plot' = 'afile/r.png'"),
        (['sweep', *model, '--vary', 'vanes=4', '--output', 'afile/s.csv'], "'afile' is a"),
        (['sweep', *model, '--vary', 'vanes=4', '--output', '/dev/full'], 'No space left'),
        (['compare', *model, '--harmonics', '1', '--output', 'afile/c.csv'], "'afile' is a"),
        (['compare', *model, '--harmonics', '1', '--plot', 'adir'], 'it is a directory'),
        (['characteristics', '--output', 'afile'], "'--output' = 'afile': cannot be written"),
        (['characteristics', '--output', 'afile/d'], "'afile' is a file"),
        (['calibrate', sheet, '--output', 'afile/m.yaml'], "'afile' is a file"),
        (['benchmark-controller', '--output', 'afile/f.csv'], "'afile' is a file"),
        (['plot', 'run.csv', '--output', 'afile/p.png'], "'afile' is a file"),
        (['simulate', *model, '--params', 'missing.yaml'], 'cannot be read'),
        (['sweep', *model, '--params', 'missing.yaml'], 'cannot be read'),
        (['compare', *model, '--params', 'missing.yaml'], 'cannot be read'),
        (['characteristics', '--params', 'missing.yaml', '--output', 'd'], 'cannot be read'),
        (['calibrate', 'missing.yaml', '--output', 'm.yaml'], 'cannot be read'),
        (['calibrate', sheet, '--base', 'missing.yaml', '--output', 'm.yaml'], 'cannot be'),
        (['calibrate', '--recording', 'nobag', '--output', 'afile/m.yaml'], "'afile' is a"),
        (['calibrate', '--recording', 'missing', '--output', 'm.yaml'], 'not a bag directory'),
        (['calibrate', '--recording', 'nobag', '--output', 'm.yaml'], 'not a readable rosbag2'),
        (['calibrate', '--recording', talker, '--output', 'm.yaml'], "none of the air motor's"),
        (['calibrate', '--recording', 'nobag', '--base', 'missing.yaml', '--output', 'm.yaml'],
         'cannot be read'),
        (['benchmark-controller', '--sensors', 'missing.yaml'], 'cannot be read'),
        (['benchmark-controller', '--controller', 'missing.yaml'], 'cannot be read'),
        (['plot', 'missing', '--output', 'p.png'], 'neither a bag directory nor a .csv'),
        (['summary', 'missing'], 'neither a bag directory nor a .csv'),
        (['summary', 'nobag'], 'not a readable rosbag2 bag'),
        (['plot', 'nobag', '--output', 'p.png'], 'not a readable rosbag2 bag'),
        (['summary', talker], "none of the air motor's topics"),
        (['plot', talker, '--output', 'p.png'], 'it holds /topic (std_msgs/msg/String)'),
    ]
    # All at once: each process spends its time importing.
    processes = [subprocess.Popen([sys.executable, '-m', 'airmotor_sim', *args], cwd=tmp_path,
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
                 for args, _ in cases]
    wrong = []
    for process, (args, message) in zip(processes, cases):
        _, err = process.communicate(timeout=300)
        lines = err.strip().splitlines()
        if not (process.returncode == 2 and len(lines) == 1 and lines[0].startswith('error: ')
                and message in lines[0]):
            wrong.append(f'{args}: exit code {process.returncode}, said {err!r}')
    assert not wrong, '\n'.join(wrong)
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        'adir', 'afile', 'nobag', 'run.csv', 'talker']        # nothing written
    assert not any((tmp_path / 'adir').iterdir())
