"""The speed-controller tuner (evaluation/tuner.py) and ``python -m airmotor_sim
tune-controller``: a bad start improved on a small budget, a params file the node's
parameter path loads, the error paths."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest

from airmotor_sim.config_schema import read_params_file, shipped_config
from airmotor_sim.control.speed_loop import CONTROLLER_SPECS, ControllerConfig
from airmotor_sim.driver.node_config import NodeConfig
from airmotor_sim.evaluation.controller_benchmark import MAX_OVERSHOOT, SETTLING_TIME
from airmotor_sim.evaluation.tuner import (
    DDS_LOOPS,
    STEP_PHASES,
    TUNED_NAMES,
    Plant,
    params_file_text,
    ratio,
    score,
    tune,
)
from airmotor_sim.offline.cluster import RunPool
from airmotor_sim.physics.params import MotorParams

#: A controller far off: a tenth of the gains, no feedforward, no overlap compensation.
BAD = ControllerConfig(kp=3e-7, ki=6e-5, feedforward_gain=0.0, dead_band_compensation=0.0)
PLANT = Plant(MotorParams(), NodeConfig(), DDS_LOOPS[::2])


def test_the_score_is_the_worst_step_against_its_targets() -> None:
    assert ratio(SETTLING_TIME, 0.0) == pytest.approx(1.0)
    assert ratio(0.1, 2 * MAX_OVERSHOOT) == pytest.approx(2.0)
    assert ratio(math.inf, 0.0) == 10.0
    met, missed = ((0.2, 5.0), (0.15, 1.0)), ((0.2, 5.0), (0.6, 1.0))
    assert score([met, met]) < 1.0 < score([met, missed])
    assert score([met, missed]) == pytest.approx(2.0 + 0.01 * (2 / 3 + 0.5 + 2 / 3 + 2) / 4)


def test_a_small_budget_improves_a_bad_controller_and_writes_a_loadable_file(
        tmp_path: Path) -> None:
    seen = []
    with RunPool(workers=2) as pool:
        result = tune(PLANT, BAD, pool, budget=43,
                      progress=lambda *report: seen.append(report))
    assert result.evaluations == 43 and [report[0] for report in seen] == [15, 29, 43]
    assert result.tuned_score < result.start_score
    assert all(after[0] < before[0] for before, after in
               zip(result.start_figures, result.tuned_figures)), 'every step settles faster'
    assert len(result.tuned_figures) == len(STEP_PHASES) == 2
    changed = {name for name in CONTROLLER_SPECS
               if getattr(result.tuned, name) != getattr(BAD, name)}
    assert changed and changed <= set(TUNED_NAMES)
    path = tmp_path / 'speed_controller.yaml'
    path.write_text(params_file_text(result, ['a test']))
    values = read_params_file(path, 'speed_controller')
    assert set(values) == set(CONTROLLER_SPECS)
    assert ControllerConfig.from_mapping(values) == result.tuned
    # The layout of the shipped file: one '/**' section, every parameter of it.
    assert set(read_params_file(shipped_config('speed_controller.yaml'),
                                'speed_controller')) == set(values)


def test_the_search_is_deterministic() -> None:
    with RunPool(workers=1) as pool:
        first = tune(PLANT, BAD, pool, budget=15)
    with RunPool(workers=2) as pool:
        assert tune(PLANT, BAD, pool, budget=15) == first


def test_a_budget_too_small_for_one_round_is_refused() -> None:
    with pytest.raises(ValueError, match='budget = 14: must be at least 15'):
        tune(PLANT, BAD, RunPool(workers=1), budget=14)


def test_the_command_writes_the_file_and_the_table(tmp_path: Path) -> None:
    start = tmp_path / 'bad.yaml'
    start.write_text('speed_controller:\n  ros__parameters:\n    kp: 3.0e-07\n'
                     '    ki: 6.0e-05\n    feedforward_gain: 0.0\n')
    done = subprocess.run(
        [sys.executable, '-m', 'airmotor_sim', 'tune-controller',
         '--params', str(shipped_config('motor.yaml')), '--controller', str(start),
         '--budget', '15', '--workers', '1', '--output', 'out/tuned.yaml',
         '--table', 'out/tuning.csv'],
        cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert 'tune-controller: 15/15 settings' in done.stderr
    assert 'settling_s' in done.stdout and 'wrote out/tuned.yaml' in done.stdout
    tuned = ControllerConfig.from_mapping(read_params_file(tmp_path / 'out/tuned.yaml',
                                                           'speed_controller'))
    assert tuned.kp != 3e-7 or tuned.ki != 6e-5 or tuned.feedforward_gain != 0.0
    rows = (tmp_path / 'out/tuning.csv').read_text().splitlines()
    assert rows[0] == 'step,figure,target,before,after' and len(rows) == 1 + 2 * 2


@pytest.mark.parametrize('arguments, message', [
    (['--params', 'missing.yaml', '--output', 't.yaml'],
     "'params_file' = 'missing.yaml': cannot be read"),
    (['--params', str(shipped_config('motor.yaml')), '--output', 'afile/t.yaml'],
     "'--output' = 'afile/t.yaml': cannot be written: 'afile' is a file"),
    (['--params', str(shipped_config('motor.yaml')), '--output', 't.yaml', '--budget', '3'],
     'budget = 3: must be at least 15'),
    (['--params', str(shipped_config('motor.yaml')), '--output', 't.yaml',
      '--workers', '2', '--scheduler', 'tcp://127.0.0.1:1'], 'cannot be given with'),
])
def test_bad_input_is_one_line_and_exit_code_2(tmp_path: Path, arguments: list,
                                               message: str) -> None:
    (tmp_path / 'afile').write_text('x')
    done = subprocess.run([sys.executable, '-m', 'airmotor_sim', 'tune-controller',
                           *arguments], cwd=tmp_path, capture_output=True, text=True,
                          timeout=300)
    lines = [line for line in done.stderr.splitlines()
             if not line.startswith('tune-controller:')]
    assert done.returncode == 2 and len(lines) == 1 and message in lines[0], done.stderr
    assert not (tmp_path / 't.yaml').exists()
