"""Parameter sweeps: the batch API and ``python -m airmotor_sim sweep``."""

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from airmotor_sim.config_schema import ParameterError
from airmotor_sim.offline.batch import SUMMARY_COLUMNS, grid, run_batch
from airmotor_sim.offline.simulate import SolverConfig, simulate, summarize
from airmotor_sim.physics.integrators import AdaptiveIntegrator
from airmotor_sim.physics.model import AirMotorModel, ValveCommand
from airmotor_sim.physics.params import MotorParams

FORWARD = ValveCommand(0.002, -0.002)


def test_grid_is_the_product_of_the_axes() -> None:
    points, cases = grid(MotorParams(), FORWARD,
                         {'vanes': [4, 8], 'load_torque': [0.0, -0.5, 0.3]})
    assert len(points) == len(cases) == 6
    assert points[5] == {'vanes': 8, 'load_torque': 0.3}
    assert cases[5].params.vanes == 8 and cases[5].command.load_torque == 0.3
    assert cases[5].command.valve_a == 0.002


def test_grid_rejects_an_invalid_value_naming_it() -> None:
    with pytest.raises(ParameterError, match="'vanes' = 2"):
        grid(MotorParams(), FORWARD, {'vanes': [8, 2]})
    with pytest.raises(ParameterError, match="'valve_a' = nan"):
        grid(MotorParams(), FORWARD, {'valve_a': [float('nan')]})


def test_batch_gives_the_same_summaries_as_single_runs() -> None:
    _, cases = grid(MotorParams(), FORWARD, {'vanes': [4, 16], 'supply_pressure': [4e5, 6e5]})
    batch = run_batch(cases, 0.3, workers=2)
    for case, summary in zip(cases, batch):
        single = summarize(simulate(case.params, case.command, 0.3))
        assert summary == single
    speeds = [s['mean_speed'] for s in batch]
    assert speeds[1] > speeds[0] and speeds[3] > speeds[2]   # more supply, more speed


@pytest.mark.parametrize('command', [ValveCommand(0.002, -0.002), ValveCommand(0.005, -0.005)])
def test_sweep_default_solver_meets_the_accuracy_bound(command: ValveCommand) -> None:
    """The sweep's default solver (BS3, 1e-6): mean speed to 1e-3, pressures to 1 kPa."""
    params = MotorParams(vanes=4)
    model = AirMotorModel(params)
    result = simulate(params, command, 0.5, SolverConfig())
    times = result['t'][1:]
    reference = AdaptiveIntegrator(model, rtol=1e-10).trajectory(
        model.initial_state(), command, times)
    omega_ref = np.array([s.omega for s in reference])
    p_a_ref = np.array([s.p_a for s in reference])
    half = times >= 0.25
    assert result['omega'][1:][half].mean() == pytest.approx(omega_ref[half].mean(), rel=1e-3)
    assert np.max(np.abs(result['p_a'][1:] - p_a_ref)) < 1000.0


def test_sweep_command_writes_one_row_per_motor(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, '-m', 'airmotor_sim', 'sweep', '--duration', '0.2', '--valve-a',
         '0.002', '--valve-b', '-0.002', '--vary', 'vanes=4,8', '--vary',
         'load_torque=0,-0.5', '--output', 'sweep.csv'],
        cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert '4 motors' in proc.stdout
    with (tmp_path / 'sweep.csv').open() as stream:
        rows = list(csv.DictReader(stream))
    assert list(rows[0]) == ['vanes', 'load_torque', *SUMMARY_COLUMNS]
    assert [(r['vanes'], r['load_torque']) for r in rows] == [
        ('4', '0'), ('4', '-0.5'), ('8', '0'), ('8', '-0.5')]
    assert float(rows[0]['mean_speed']) > float(rows[1]['mean_speed']) > 0


def test_sweep_bad_axis_is_one_error_line(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, '-m', 'airmotor_sim', 'sweep', '--duration', '0.1',
                           '--vary', 'vanes'], cwd=tmp_path, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip() == "error: parameter '--vary' = 'vanes': must have the form " \
                                  "NAME=V1,V2,..."
