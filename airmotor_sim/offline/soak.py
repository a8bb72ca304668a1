"""A soak of the model: random valve and load commands held 10-100 ms each, checked throughout.

Plain Python over the offline API (no ROS): the node's integrator
(:class:`~airmotor_sim.physics.integrators.FixedStepIntegrator` at the node's ``max_step``) is
advanced command by command, and after every command the state must be finite, both
pressures positive, and the mass balance of docs/model.md must close:
``m_a + m_b - (m_a + m_b)(0) = m_supplied - m_exhausted``. Used by the test suite (a few
simulated seconds per case) and ``bench/soak.py`` (10 simulated minutes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from airmotor_sim.driver.node_config import NodeConfig
from airmotor_sim.physics.integrators import FixedStepIntegrator
from airmotor_sim.physics.model import (
    M_A,
    M_B,
    M_EXHAUSTED,
    M_SUPPLIED,
    P_A,
    P_B,
    AirMotorModel,
    ValveCommand,
)
from airmotor_sim.physics.params import MotorParams

#: Shortest and longest time a random command is held, s.
HOLD_RANGE = (0.01, 0.1)


@dataclass(frozen=True)
class SoakReport:
    """What a soak saw.

    Attributes
    ----------
    commands : int
        Random commands applied.
    simulated : float
        Simulated time in s.
    worst_mass_residual : float
        Largest ``|m_a + m_b - m_0 - (m_supplied - m_exhausted)|`` over the run, relative
        to ``m_0 + m_supplied`` (the most gas the motor has held or taken in).
    min_pressure, max_pressure : float
        Extremes of both chamber pressures after each command, Pa.
    max_speed : float
        Largest ``|omega|`` after a command, rad/s.
    all_finite : bool
        Every state after a command was finite.
    """

    commands: int
    simulated: float
    worst_mass_residual: float
    min_pressure: float
    max_pressure: float
    max_speed: float
    all_finite: bool


def held_rotor_torque(model: AirMotorModel) -> float:
    """Return the torque in N m at rest with chamber A at supply and B at exhaust pressure."""
    params = model.params
    state = model.initial_state()
    x = list(state.x)
    x[P_A], x[P_B] = params.supply_pressure, params.exhaust_pressure
    return abs(model.applied_torque(tuple(x), state.mode, ValveCommand()))


def soak(params: MotorParams, duration: float, seed: int = 0,
         max_step: float = NodeConfig().max_step) -> SoakReport:
    """Drive the model with random commands for ``duration`` simulated seconds.

    Each command holds both spool displacements uniform in ±``max_spool_displacement``
    and a load torque uniform in ± the held rotor's torque (:func:`held_rotor_torque`) for a time
    uniform in :data:`HOLD_RANGE`.

    Parameters
    ----------
    params : MotorParams
        The motor.
    duration : float
        Simulated time in s.
    seed : int
        Seed of the command sequence.
    max_step : float
        Integrator step in s (the node's by default).

    Returns
    -------
    SoakReport
        Figures of the run.

    Raises
    ------
    NonFiniteStateError
        If the integrator meets a non-finite state (the soak's failure).
    """
    model = AirMotorModel(params)
    integrator = FixedStepIntegrator(model, max_step=max_step)
    rng = np.random.default_rng(seed)
    spool, load = params.max_spool_displacement, held_rotor_torque(model)
    state = model.initial_state()
    initial_mass = state.x[M_A] + state.x[M_B]
    commands, worst = 0, 0.0
    low, high, fastest, finite = math.inf, -math.inf, 0.0, True
    while state.t < duration:
        valve_a, valve_b = rng.uniform(-spool, spool, 2)
        command = ValveCommand(float(valve_a), float(valve_b),
                               float(rng.uniform(-load, load)))
        state = integrator.advance(state, command, float(rng.uniform(*HOLD_RANGE)))
        commands += 1
        x = state.x
        residual = (x[M_A] + x[M_B] - initial_mass) - (x[M_SUPPLIED] - x[M_EXHAUSTED])
        worst = max(worst, abs(residual) / (initial_mass + x[M_SUPPLIED]))
        low, high = min(low, state.p_a, state.p_b), max(high, state.p_a, state.p_b)
        fastest = max(fastest, abs(state.omega))
        finite = finite and state.is_finite()
    return SoakReport(commands, state.t, worst, low, high, fastest, finite)
