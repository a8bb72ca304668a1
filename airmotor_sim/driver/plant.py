"""The plant stage of the driver: the motor model, its integrator and its state.

:class:`Plant` advances the state over an interval with the valve command of the
command stage, in RK4 steps of at most ``max_step``
(:meth:`~airmotor_sim.physics.integrators.FixedStepIntegrator.advance` splits it).
It applies the faults that change the motor itself (:mod:`airmotor_sim.driver.faults`:
``supply_loss``, ``leak``) as disturbed constants of the same model, so the
integrator's compiled kernel and tolerances serve unchanged. It accounts the air drawn
and exhausted across resets and carries the state over to new parameters.

A non-finite state (:class:`~airmotor_sim.physics.integrators.NonFiniteStateError`, or
a non-finite air counter) is never kept: the state goes back to the initial state, the
error is latched (:attr:`Plant.latched_error`, the diagnostics level stays ERROR until
a reset) and reported, while the cause recurs at most once per
:data:`~airmotor_sim.driver.events.LOG_THROTTLE_INTERVAL`; the runtime closes the
valves.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from airmotor_sim.driver.events import EventLog
from airmotor_sim.driver.faults import LEAK, SUPPLY_LOSS
from airmotor_sim.driver.node_config import NodeConfig
from airmotor_sim.driver.sensors import Sample
from airmotor_sim.physics.cells import CellMotorModel, motor_model, node_integrator
from airmotor_sim.physics.integrators import NonFiniteStateError
from airmotor_sim.physics.model import M_EXHAUSTED, M_SUPPLIED, ValveCommand
from airmotor_sim.physics.params import MotorParams

#: The throttle key of the non-finite state error.
_STATE_NON_FINITE = ('state', 'non-finite')


@dataclass(frozen=True)
class PlantSettings:
    """What the plant stage reads of the node's settings.

    Attributes
    ----------
    max_step : float
        Longest RK4 step in s.
    fault_time_constant : float
        Time constant of the supply pressure's fall under ``supply_loss``, s.
    fault_leak_conductance : float
        Conductance of the ``leak`` fault, kg/(s Pa).
    """

    max_step: float
    fault_time_constant: float
    fault_leak_conductance: float

    @classmethod
    def of(cls, config: NodeConfig) -> PlantSettings:
        """Return the plant settings of the node settings."""
        return cls(config.max_step, config.fault_time_constant, config.fault_leak_conductance)


class Plant:
    """The motor: model, integrator, state, plant faults and air accounting.

    Parameters
    ----------
    params : MotorParams
        Validated model parameters.
    settings : PlantSettings
        The stage's settings.
    log : EventLog
        Where the stage's events go.
    """

    def __init__(self, params: MotorParams, settings: PlantSettings, log: EventLog) -> None:
        self.params = params
        self.settings = settings
        self._log = log
        self.model = motor_model(params)
        self.integrator = node_integrator(self.model, settings.max_step)
        self.state = self.model.initial_state()
        #: How many non-finite states were replaced by the initial state since start.
        self.recoveries = 0
        #: The latched error of the last non-finite state, None until one and after
        #: :meth:`reset`.
        self.latched_error: str | None = None
        # Air drawn and exhausted before the last return to the initial state, in kg
        # (the state's counters start again from 0 with it).
        self._air_before_initial = [0.0, 0.0]
        # The plant faults: the model time supply_loss was injected at, and the leak.
        self._supply_lost_at: float | None = None
        self._leaking = False

    def configure(self, params: MotorParams, settings: PlantSettings,
                  command: ValveCommand) -> None:
        """Take new parameters and settings between ticks: the state carries over
        (:meth:`AirMotorModel.rebase`)."""
        if params != self.params:
            self.params = params
            self.model = motor_model(params)
            self.state = self.model.rebase(self.state, command)
        self.settings = settings
        self.integrator = node_integrator(self.model, settings.max_step)

    def advance(self, command: ValveCommand, duration: float, now_ns: int) -> bool:
        """Integrate the state over ``duration`` s with ``command``.

        Parameters
        ----------
        command : ValveCommand
            The inputs, held over the interval.
        duration : float
            Interval in s (>= 0).
        now_ns : int
            Node-clock time for the throttle of the error message, ns.

        Returns
        -------
        bool
            False if the state went non-finite: then it is the initial state again and
            the error latched (module docstring); the caller closes the valves.
        """
        try:
            state = self.integrator.advance(self.state, command, duration,
                                            self._disturbed_constants())
            # The integrator checks phi, omega and the pressures. Of the bookkeeping
            # states, the air counters are published (diagnostics); the chamber masses
            # are neither published nor fed back into the dynamics.
            if not (math.isfinite(state.x[M_SUPPLIED]) and math.isfinite(state.x[M_EXHAUSTED])):
                raise NonFiniteStateError(f'non-finite air counter at t = {state.t:.6f} s: '
                                          f'{state.x[M_SUPPLIED]!r}, {state.x[M_EXHAUSTED]!r}')
        except NonFiniteStateError as exc:
            self.recoveries += 1
            self.latched_error = str(exc)
            self.reinitialise()
            # A cause that stays (a load no step can follow) recurs every tick.
            self._log.throttled('error', _STATE_NON_FINITE, now_ns,
                                f'{exc}; valves closed and state reset to the initial state')
            return False
        self.state = state
        return True

    def _disturbed_constants(self) -> tuple | None:
        """Return the model's constants as the plant faults make them, or None without
        one."""
        if self._supply_lost_at is None and not self._leaking:
            return None
        return self.model.disturbed_constants(
            self.supply_pressure, self.settings.fault_leak_conductance if self._leaking else 0.0)

    @property
    def supply_pressure(self) -> float:
        """The supply pressure in force now in Pa (falling while ``supply_loss`` is injected)."""
        p = self.params
        if self._supply_lost_at is None:
            return p.supply_pressure
        elapsed = max(0.0, self.state.t - self._supply_lost_at)
        return p.exhaust_pressure + (p.supply_pressure - p.exhaust_pressure) * math.exp(
            -elapsed / self.settings.fault_time_constant)

    @property
    def needs_every_period(self) -> bool:
        """True while the plant changes from period to period (``supply_loss``)."""
        return self._supply_lost_at is not None

    def set_fault(self, name: str, injected: bool) -> None:
        """Inject or clear a plant fault (``supply_loss`` or ``leak``) from now on."""
        if name == SUPPLY_LOSS:
            self._supply_lost_at = self.state.t if injected else None
        elif name == LEAK:
            self._leaking = injected
        else:
            raise ValueError(f'{name} is not a fault of the plant')

    def hold_spool(self, valve: str) -> float:
        """Stop the spool of valve ``valve`` ('a' or 'b') where it is; return its
        opening in m."""
        self.state = self.model.hold_spool(self.state, valve)
        return self.model.spool_position(self.state, valve)

    def reinitialise(self) -> None:
        """Go back to the initial state at the current model time (the air counted so
        far is kept)."""
        x = self.state.x
        if math.isfinite(x[M_SUPPLIED]) and math.isfinite(x[M_EXHAUSTED]):
            self._air_before_initial[0] += x[M_SUPPLIED]
            self._air_before_initial[1] += x[M_EXHAUSTED]
        self.state = self.model.initial_state(self.state.t)

    def reset(self) -> None:
        """:meth:`reinitialise` and clear the latched error (a new one is reported at once)."""
        self.reinitialise()
        self.latched_error = None
        self._log.forget(_STATE_NON_FINITE)

    def air_consumed(self) -> tuple[float, float]:
        """Return the air drawn from supply and given to exhaust since start, in kg."""
        x = self.state.x
        return (self._air_before_initial[0] + x[M_SUPPLIED],
                self._air_before_initial[1] + x[M_EXHAUSTED])

    def cell_pressures(self) -> list[float] | None:
        """Return the pressure of each cell in Pa (``volume_model: cells``), else None."""
        if not isinstance(self.model, CellMotorModel):
            return None
        return self.model.cell_pressures(self.state).tolist()

    def sample(self, stamp_ns: int, command: ValveCommand) -> Sample:
        """Return the current state's outputs (the ground truth) stamped ``stamp_ns``."""
        state = self.state
        out = self.model.outputs(state, command)
        return Sample(stamp_ns, state.phi, state.omega, out.torque, state.p_a, state.p_b,
                      out.temperature_a, out.temperature_b)
