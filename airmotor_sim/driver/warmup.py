"""Compile (or load) the physics kernels before a node goes live.

numba compiles a kernel at its first call, which takes seconds on a cold cache (the
first start after an install). A node that went live first would publish its initial
state and then freeze while the next kernels compile. :func:`warm_up` runs everything
the node's loop runs, on a throwaway :class:`~airmotor_sim.driver.runtime.MotorRuntime`,
so that the loop never compiles: both valves forward (breakaway from stiction, vane
passages), then reversed (the rotor stops, sticks and turns back), a load torque, the
diagnostics report, a parameter change, a reset, for each vane transition (which can
be changed at run time) and on the simulated clock as well as the node clock, and with
``volume_model: cells`` the cell pressures of the ``cell_pressures`` topic.

The kernels' types depend on the model's structure (``vanes``, ``volume_model``,
``fourier_harmonics``), not on its values, so the warm-up runs the default motor with
the node's structure, which is sure to move; the node's own parameters only if that
combination is not a valid motor.
"""

from __future__ import annotations

from airmotor_sim.config_schema import ParameterError
from airmotor_sim.driver.node_config import NodeConfig
from airmotor_sim.driver.runtime import Input, MotorRuntime
from airmotor_sim.physics.jit import COMPILED
from airmotor_sim.physics.params import VANE_TRANSITIONS, MotorParams

#: Valve opening of the warm-up, m, and the time driven in each direction, s.
OPENING = 0.002
DRIVE_TIME = 0.3


def _structure_of(params: MotorParams) -> MotorParams:
    try:
        return MotorParams(vanes=params.vanes, volume_model=params.volume_model,
                           fourier_harmonics=params.fourier_harmonics)
    except ParameterError:
        return params


def warm_up(params: MotorParams, config: NodeConfig) -> None:
    """Run every kernel the node's loop calls once, so that numba compiles them now.

    Does nothing when the physics runs as plain Python (nothing to compile).

    Parameters
    ----------
    params : MotorParams
        The node's model parameters.
    config : NodeConfig
        The node's loop settings.
    """
    if not COMPILED:
        return
    base = _structure_of(params)
    period_ns = config.physics_period_ns
    ticks = round(DRIVE_TIME / config.physics_period)
    for transition in VANE_TRANSITIONS:
        motor = base.replace(vane_transition=transition)
        runtime = MotorRuntime(motor, config)
        now = 0
        for direction in (1.0, -1.0):
            runtime.receive(Input.VALVE_A, direction * OPENING, now)
            runtime.receive(Input.VALVE_B, -direction * OPENING, now)
            for _ in range(ticks):
                runtime.tick(now)
                now += period_ns
        runtime.receive(Input.LOAD_TORQUE, -0.1, now)
        runtime.request(motor.replace(supply_pressure=0.9 * motor.supply_pressure), config)
        runtime.tick(now)
        runtime.diagnostics(now)
        runtime.plant.cell_pressures()          # motor_node's cell_pressures topic (cells)
        runtime.reset()
        simulated = MotorRuntime(motor, config.replace(publish_clock=True))
        simulated.receive(Input.VALVE_A, OPENING, 0)
        for _ in range(10):
            simulated.tick_simulated()
