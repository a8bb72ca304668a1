"""The offline command line, end to end in a subprocess."""

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from airmotor_sim import cli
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
