"""With every physics option at its default the model is bit-for-bit the paper model.

``test/data/paper_model_reference.npz`` holds full trajectories and right-hand sides
computed by :func:`reference_runs` with the model as it was before any option beyond
the paper existed (commit 793051d). Every later option defaults to off; these tests
compare today's model with that record to :data:`RTOL` of each column's scale. Not bit
for bit: numpy's and libm's results differ in the last bits between CPUs (SIMD paths,
libm versions), and the record was made on one of them; a change of the model, even of
one rounding in a formula, moves the trajectories by far more (the last test shows the
comparison sees a change of 1e-9). States and
sample columns added since (the valve spools) are not part of the record: the paper's
eight states and fourteen columns are.

The runs are pinned to the node's integrator, RK4 at max_step 1e-4 s
(:class:`FixedStepIntegrator`), the integrator of the record: since issue 15 the offline
default is Bogacki-Shampine 3(2) under error control, whose results differ from RK4's by
the two methods' errors, not by a change of the model. The node's RK4 now carries an
error estimate too; where it cuts no step (every run here) its steps and results are
the record's.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from airmotor_sim.physics.integrators import SAMPLE_COLUMNS, FixedStepIntegrator
from airmotor_sim.physics.model import (
    AirMotorModel,
    ValveCommand,
    derivatives_k,
    motion_direction_k,
)
from airmotor_sim.physics.params import MotorParams

REFERENCE = Path(__file__).resolve().parent / 'data' / 'paper_model_reference.npz'
#: Tolerance of a value against its record, relative to the largest magnitude of its
#: column (last-bit differences between CPUs grow over a run, but not to this).
RTOL = 1e-11

#: (vanes, vane_transition, volume_model) of the recorded runs.
CASES = [(n, t, 'exact') for n in (4, 5, 8, 16) for t in ('paper', 'conservative')] + [
    (8, 'paper', 'fourier'), (8, 'conservative', 'fourier')]
#: The paper's states and sample columns, the part of today's the record holds.
PAPER_STATES, PAPER_COLUMNS = 8, 14
#: Each run: forward with a load, then valves closed (the rotor slows and sticks); and
#: reverse.
SEGMENTS = {'forward': (ValveCommand(0.003, -0.003, 0.2), ValveCommand(0.0, 0.0, 0.2)),
            'reverse': (ValveCommand(-0.002, 0.004, -0.1), ValveCommand(-0.002, 0.0, 0.0))}


def reference_runs() -> dict[str, np.ndarray]:
    """Return the sample rows of every case and segment pair, and right-hand sides."""
    runs = {}
    rng = np.random.default_rng(16)
    for vanes, transition, volumes in CASES:
        params = MotorParams(vanes=vanes, vane_transition=transition,
                             volume_model=volumes)
        model = AirMotorModel(params)
        integrator = FixedStepIntegrator(model, max_step=1e-4)
        for name, (first, second) in SEGMENTS.items():
            rows_1, state = integrator.sample(model.initial_state(), first, 2e-3, 100)
            rows_2, _ = integrator.sample(state, second, 2e-3, 50)
            runs[f'{vanes}-{transition}-{volumes}-{name}'] = np.vstack(
                [rows_1, rows_2])[:, :PAPER_COLUMNS]
        states = []
        for _ in range(50):
            x = (rng.uniform(-3, 3), rng.uniform(-80, 80), rng.uniform(1.1e5, 6e5),
                 rng.uniform(1.1e5, 6e5), 1e-4, 1e-4, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
            a_drives = bool(rng.integers(2))
            sector = model.chambers.sector_of(x[0], a_drives)
            valves = rng.uniform(-0.005, 0.005, 2)
            load = rng.uniform(-1, 1)
            direction = motion_direction_k(model.constants, x, sector, a_drives, load)
            dx = derivatives_k(model.constants, x, sector, a_drives, False, direction,
                               valves[0], valves[1], load)
            states.append((*x[:PAPER_STATES], *dx[:PAPER_STATES]))
        runs[f'{vanes}-{transition}-{volumes}-rhs'] = np.array(states)
    return runs


def mismatches(rows: np.ndarray, recorded: np.ndarray) -> int:
    """Return how many values of ``rows`` differ from ``recorded`` by more than
    :data:`RTOL` of their column's largest magnitude (or differ in shape: all)."""
    if rows.shape != recorded.shape:
        return rows.size
    scale = np.max(np.abs(recorded), axis=0)
    return int(np.count_nonzero(np.abs(rows - recorded) > RTOL * scale))


def test_every_trajectory_and_right_hand_side_is_the_recorded_one() -> None:
    recorded = np.load(REFERENCE)
    today = reference_runs()
    assert sorted(recorded.files) == sorted(today)
    for name, rows in today.items():
        assert mismatches(rows, recorded[name]) == 0, name


def test_the_comparison_ignores_the_last_bits_and_sees_a_change_of_a_billionth() -> None:
    recorded = np.load(REFERENCE)
    name = f'{CASES[0][0]}-{CASES[0][1]}-{CASES[0][2]}-forward'
    column = SAMPLE_COLUMNS.index('omega')
    row = int(np.argmax(np.abs(recorded[name][:, column])))        # the fastest sample
    last_bits = recorded[name].copy()
    last_bits[row, column] = np.nextafter(np.nextafter(last_bits[row, column], np.inf),
                                          np.inf)
    assert mismatches(last_bits, recorded[name]) == 0
    changed = recorded[name].copy()
    changed[row, column] *= 1.0 + 1e-9
    assert mismatches(changed, recorded[name]) == 1
