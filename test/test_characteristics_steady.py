"""Steady-state detection: a run settles when two successive windows of whole
revolutions agree; a rotor held by stiction is stalled."""

from __future__ import annotations

from airmotor_sim.characteristics.steady import RUNNING, STALLED, UNSETTLED, Settling, steady_state
from airmotor_sim.cli import load_params
from airmotor_sim.harness.processes import shipped_config
from airmotor_sim.offline.simulate import simulate
from airmotor_sim.physics.model import ValveCommand

REALISTIC = str(shipped_config('motor_realistic.yaml'))


def test_steady_state_needs_two_equal_windows_and_a_stuck_rotor_is_stalled() -> None:
    params = load_params(REALISTIC, [])
    x = params.max_spool_displacement
    settling = Settling()
    # 0.1 s from rest: still accelerating, not settled.
    assert steady_state(simulate(params, ValveCommand(x, -x), 0.1), settling).status == \
        UNSETTLED
    running = steady_state(simulate(params, ValveCommand(x, -x), 1.0), settling)
    assert running.status == RUNNING and running.revolutions >= 1
    # A rotor that stiction holds against the gas torque.
    held = steady_state(simulate(params.replace(stiction_torque=100.0), ValveCommand(x, -x),
                                 0.5), settling)
    assert (held.status, held.speed) == (STALLED, 0.0)
    assert held.air_consumption > 0.0                       # the leakage
