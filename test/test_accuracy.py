"""Accuracy without step tuning: random motors of the envelope against the tight reference.

The targets of issue 15, for every motor in
:data:`airmotor_sim.offline.accuracy.PARAMETER_RANGES`: mean speed within 1e-3 (relative)
and pressures within 1 kPa of LSODA at rtol 1e-10, at the offline default (BS3,
rtol = atol = 1e-6) and with the node's integrator at its defaults (RK4, max_step
1e-3 s: NodeConfig). bench/accuracy.py runs 200 motors for 0.3 s and reports the worst cases.

The reference runs of the seeded motors (LSODA at rtol 1e-10 in Python, some ten
seconds for all) are recorded in ``test/data/accuracy_reference.npz``; a test checks
that the record is that of today's seeded draws and recomputes one of them.
Regenerate it with ``python -P test/test_accuracy.py`` after a change of the model or of
the draws.

The record is compared within tolerances, never bit for bit: the draws are exact, but
what is derived from them (the load torque from the stall torque, an inertia through
``exp``) and every solver result go through numpy and libm functions whose last bits
differ between CPUs (SIMD paths, libm versions). Strings and integers are compared
exactly, floats to :data:`CASE_RTOL`, the live reference run to :data:`REFERENCE_RTOL`,
far inside any effect a change of the model or of the draws has.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from airmotor_sim.cli import load_params
from airmotor_sim.driver.node_config import NodeConfig
from airmotor_sim.harness.processes import shipped_config
from airmotor_sim.offline.accuracy import integrator_errors, random_case, reference_rows
from airmotor_sim.offline.batch import Case
from airmotor_sim.offline.simulate import SolverConfig
from airmotor_sim.physics.integrators import FixedStepIntegrator
from airmotor_sim.physics.model import AirMotorModel, ValveCommand
from airmotor_sim.physics.params import MotorParams

REFERENCE = Path(__file__).resolve().parent / 'data' / 'accuracy_reference.npz'
SEED = 20151
COUNT = 30
DURATION = 0.15
INTERVAL = 1e-3
SAMPLES = round(DURATION / INTERVAL)
#: Relative tolerance of a recorded case's float values (derived ones differ in the last
#: bits between CPUs).
CASE_RTOL = 1e-12
#: Tolerances of a live reference run against its record: a hundred times LSODA's rtol
#: (a CPU whose libm differs in the last bit steps differently, within the tolerance).
REFERENCE_RTOL, REFERENCE_ATOL = 1e-8, 1e-6


def random_cases() -> list[Case]:
    """The seeded motors and commands of the test."""
    rng = np.random.default_rng(SEED)
    return [random_case(rng) for _ in range(COUNT)]


def case_values(case: Case) -> dict[str, object]:
    """A case as plain values: every parameter and the three inputs."""
    command = case.command
    return {**case.params.as_dict(), 'valve_a': command.valve_a,
            'valve_b': command.valve_b, 'load_torque': command.load_torque}


def case_differences(recorded: dict[str, object], today: dict[str, object]) -> list[str]:
    """Return what differs between a recorded and today's case beyond :data:`CASE_RTOL`.

    Strings, integers and booleans must be equal; floats within :data:`CASE_RTOL`. A
    parameter added after the record, at its default today, is no difference.
    """
    defaults = MotorParams().as_dict()
    differences = [f'{name}: recorded {recorded.get(name)!r}, today {value!r}'
                   for name, value in today.items()
                   if not (name not in recorded and name in defaults
                           and value == defaults[name])
                   and not (isinstance(value, float) and isinstance(recorded.get(name), float)
                           and math.isclose(value, recorded[name], rel_tol=CASE_RTOL,
                                            abs_tol=1e-300))
                   and recorded.get(name) != value]
    return differences + [f'{name}: recorded, not drawn today' for name in recorded
                          if name not in today]


def reference_runs(cases: list[Case]) -> dict[str, np.ndarray]:
    """What the record holds: each case's values (JSON) and :func:`reference_rows`
    (rows, sectors)."""
    runs = [reference_rows(case, INTERVAL, SAMPLES) for case in cases]
    return {'cases': np.array([json.dumps(case_values(case)) for case in cases]),
            'rows': np.stack([rows for rows, _ in runs]),
            'sectors': np.stack([sectors for _, sectors in runs])}


@pytest.fixture(scope='module')
def cases_and_references() -> list:
    cases = random_cases()
    recorded = np.load(REFERENCE)
    assert len(recorded['cases']) == len(cases)
    for index, (text, case) in enumerate(zip(recorded['cases'], cases)):
        differences = case_differences(json.loads(str(text)), case_values(case))
        assert not differences, (f'case {index} of the seeded draws changed '
                                 f'(regenerate test/data/accuracy_reference.npz): '
                                 + '; '.join(differences))
    return [(case, (rows, sectors)) for case, rows, sectors
            in zip(cases, recorded['rows'], recorded['sectors'])]


def test_the_recorded_reference_is_the_reference_solvers(cases_and_references) -> None:
    case, (rows, sectors) = cases_and_references[0]
    live_rows, live_sectors = reference_rows(case, INTERVAL, SAMPLES)
    np.testing.assert_allclose(live_rows, rows, rtol=REFERENCE_RTOL, atol=REFERENCE_ATOL)
    assert np.array_equal(live_sectors, sectors)


def test_a_recorded_case_differing_beyond_the_last_bits_is_seen() -> None:
    today = case_values(random_cases()[0])
    last_bit = {**today, 'load_torque': math.nextafter(today['load_torque'], math.inf)}
    assert case_differences(last_bit, today) == []
    changed = {**today, 'inertia': today['inertia'] * (1.0 + 1e-9)}
    assert [d.split(':')[0] for d in case_differences(changed, today)] == ['inertia']
    assert case_differences({**today, 'vanes': today['vanes'] + 1}, today)
    assert case_differences({**today, 'vane_transition': 'other'}, today)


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
                      else FixedStepIntegrator(model, NodeConfig().max_step))
        errors = integrator_errors(case, integrator, DURATION, INTERVAL, reference)
        assert errors.mean_speed <= 1e-3, (case, errors)
        assert errors.pressure <= 1000.0, (case, errors)
        # Samples left out of the pressure check: only where a vane passage of the run
        # and of the reference fall on either side of a sample.
        assert errors.mismatched <= 2, (case, errors)
        worst_speed = max(worst_speed, errors.mean_speed)
        worst_pressure = max(worst_pressure, errors.pressure)
    # What this set measures (the docstring of SolverConfig points here): well inside.
    assert worst_speed < 5e-4 and worst_pressure < 500.0


@pytest.mark.parametrize('command', [ValveCommand(0.005, -0.005, 0.3),
                                     ValveCommand(-0.003, 0.004, -0.2)])
def test_every_option_on_meets_the_targets_at_both_defaults(command: ValveCommand) -> None:
    """config/motor_realistic.yaml: second-order spools (their states under error
    control too), leakage, dead volumes, ISO 6358 flow, the energy model with wall heat."""
    case = Case(load_params(str(shipped_config('motor_realistic.yaml')), []), command)
    reference = reference_rows(case, INTERVAL, SAMPLES)
    model = AirMotorModel(case.params)
    for integrator in (SolverConfig().integrator(model),
                       FixedStepIntegrator(model, NodeConfig().max_step)):
        errors = integrator_errors(case, integrator, DURATION, INTERVAL, reference)
        assert errors.mean_speed <= 1e-3 and errors.pressure <= 1000.0, errors
        assert errors.mismatched <= 2, errors
    assert np.max(np.abs(reference[0][:, 1])) > 10.0                 # it runs


if __name__ == '__main__':
    np.savez_compressed(REFERENCE, **reference_runs(random_cases()))
    print(f'wrote {REFERENCE}')
