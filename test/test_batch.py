"""Parameter sweeps: the batch API and ``python -m airmotor_sim sweep``."""

import csv
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from airmotor_sim.config_schema import ParameterError
from airmotor_sim.offline.batch import (
    IN_FLIGHT_PER_WORKER,
    SUMMARY_COLUMNS,
    grid,
    grid_points,
    run_batch,
    stream_batch,
    sweep_rows,
)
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


def test_streamed_sweep_rows_are_the_rows_of_the_collected_batch() -> None:
    axes = {'vanes': [4, 8], 'supply_pressure': [4e5, 6e5], 'load_torque': [0.0, -0.4]}
    points, cases = grid(MotorParams(), FORWARD, axes)
    collected = [[point[n] for n in axes] + [summary[c] for c in SUMMARY_COLUMNS]
                 for point, summary in zip(points, run_batch(cases, 0.2, workers=2))]
    streamed = list(sweep_rows(MotorParams(), FORWARD, axes, 0.2, workers=2))
    assert streamed == collected
    assert len({row[3] for row in streamed}) == 8            # eight different motors


def test_a_stream_reads_its_cases_only_a_few_ahead() -> None:
    """Memory flat in the number of motors: the cases are taken as workers free up."""
    _, cases = grid(MotorParams(), FORWARD, {'load_torque': [0.0, -0.1, -0.2]})
    taken = []

    def many():
        for i in range(1000):
            taken.append(i)
            yield cases[i % 3]

    stream = stream_batch(many(), 0.01, workers=2)
    first = next(stream)
    assert first['mean_speed'] > 0.0
    assert len(taken) <= IN_FLIGHT_PER_WORKER * 2 + 1
    stream.close()                                  # the pending cases are dropped
    assert len(taken) < 1000


def test_a_stream_needs_one_duration_per_case() -> None:
    _, cases = grid(MotorParams(), FORWARD, {'vanes': [4, 8]})
    with pytest.raises(ValueError, match='fewer durations than cases'):
        list(stream_batch(cases, [0.01]))
    with pytest.raises(ValueError, match='more durations than cases'):
        list(stream_batch(cases, [0.01, 0.01, 0.01]))
    with pytest.raises(ValueError, match='1 durations for 2 cases'):
        run_batch(cases, [0.01])


def test_a_sweep_refuses_a_bad_value_before_it_simulates_a_motor() -> None:
    rows = sweep_rows(MotorParams(), FORWARD, {'vanes': [4, 8, 2]}, 0.1)
    with pytest.raises(ParameterError, match="'vanes' = 2"):
        next(rows)
    rows = sweep_rows(MotorParams(), FORWARD, {'vanes': [4, 8], 'valve_b': [-0.002, math.inf]},
                      0.1)
    with pytest.raises(ParameterError, match="'valve_b' = inf"):
        next(rows)


def test_cases_differing_in_their_inputs_share_their_parameters() -> None:
    pairs = list(grid_points(MotorParams(), FORWARD, {'vanes': [4, 8], 'load_torque': [0.0, 0.1]}))
    assert pairs[0][1].params is pairs[1][1].params
    assert pairs[1][1].params is not pairs[2][1].params
    assert pairs[2][1].params.vanes == 8 and pairs[3][1].command.load_torque == 0.1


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
