"""Accuracy without step tuning: random motors of the envelope against the tight reference.

The targets of issue 15, for every motor in
:data:`airmotor_sim.offline.accuracy.PARAMETER_RANGES`: mean speed within 1e-3 (relative)
and pressures within 1 kPa of LSODA at rtol 1e-10, at the offline default (BS3,
rtol = atol = 1e-6) and with the node's integrator at its defaults (RK4, max_step
1e-4 s). bench/accuracy.py runs 200 motors for 0.3 s and reports the worst cases.
"""

from __future__ import annotations

import numpy as np
import pytest

from airmotor_sim.offline.accuracy import compare, random_case, reference_rows
from airmotor_sim.offline.simulate import SolverConfig
from airmotor_sim.physics.integrators import FixedStepIntegrator
from airmotor_sim.physics.model import AirMotorModel

COUNT = 30
DURATION = 0.15
INTERVAL = 1e-3


@pytest.fixture(scope='module')
def cases_and_references() -> list:
    rng = np.random.default_rng(20151)
    cases = [random_case(rng) for _ in range(COUNT)]
    return [(case, reference_rows(case, INTERVAL, round(DURATION / INTERVAL)))
            for case in cases]


def test_the_random_set_covers_what_the_targets_are_stated_for(cases_and_references) -> None:
    cases = [case for case, _ in cases_and_references]
    transitions = {case.params.vane_transition for case in cases}
    assert transitions == {'paper', 'conservative'}
    opening = max(max(abs(c.command.valve_a), abs(c.command.valve_b))
                  / c.params.max_spool_displacement for c in cases)
    assert opening > 0.9                                  # up to max_spool_displacement
    assert sum(abs(c.command.load_torque) > 0.05 for c in cases) > COUNT // 2
    assert len({c.params.vanes for c in cases}) > 10
    assert any(c.params.volume_model == 'fourier' for c in cases)
    moving = [ref[:, 1] for _, (ref, _) in cases_and_references]
    assert sum(np.max(np.abs(w)) > 10.0 for w in moving) > COUNT // 2


@pytest.mark.parametrize('solver', ['offline default', 'node default'])
def test_every_random_motor_meets_the_targets_without_tuning_a_step(
        cases_and_references, solver: str) -> None:
    worst_speed = worst_pressure = 0.0
    for case, reference in cases_and_references:
        model = AirMotorModel(case.params)
        integrator = (SolverConfig().integrator(model) if solver == 'offline default'
                      else FixedStepIntegrator(model))
        errors = compare(case, integrator, DURATION, INTERVAL, reference)
        assert errors.mean_speed <= 1e-3, (case, errors)
        assert errors.pressure <= 1000.0, (case, errors)
        # Samples left out of the pressure check: only where a vane passage of the run
        # and of the reference fall on either side of a sample.
        assert errors.mismatched <= 2, (case, errors)
        worst_speed = max(worst_speed, errors.mean_speed)
        worst_pressure = max(worst_pressure, errors.pressure)
    # What this set measures (the docstring of SolverConfig points here): well inside.
    assert worst_speed < 5e-4 and worst_pressure < 500.0
