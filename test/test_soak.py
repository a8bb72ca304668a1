"""A short soak through the offline API: random valve and load commands, every state checked."""

from __future__ import annotations

import pytest

from airmotor_sim.offline.soak import HOLD_RANGE, soak
from airmotor_sim.physics.params import MotorParams

DURATION = 30.0         # simulated s per case; bench/soak.py runs 600


@pytest.mark.parametrize('transition', ['paper', 'conservative'])
@pytest.mark.parametrize('vanes', [8, 4, 16])
def test_random_commands_keep_the_state_finite_and_the_mass_balance_closed(
        vanes: int, transition: str) -> None:
    params = MotorParams().replace(vanes=vanes, vane_transition=transition)
    report = soak(params, DURATION, seed=vanes)
    assert report.simulated >= DURATION
    assert report.commands >= DURATION / HOLD_RANGE[1]
    assert report.all_finite
    assert 0.0 < report.min_pressure and report.max_pressure < 10 * params.supply_pressure
    assert report.max_speed > 10.0                  # the commands did drive the rotor
    assert report.worst_mass_residual < 1e-6
