"""The air motor as a hybrid dynamical system: state, inputs, right-hand side, jumps.

Continuous state (the paper's x1..x4 plus mass bookkeeping), in this order:

    phi, omega, p_a, p_b, m_a, m_b, m_supplied, m_exhausted

- x1 = phi (rad), x2 = omega (rad/s), x3 = P_a, x4 = P_b (absolute Pa).
- m_a, m_b: gas mass in each chamber (kg), integrated from the mass flows, and the
  mass drawn from the supply and given to the exhaust (kg). They do not feed back into
  the paper's dynamics; they make air consumption and the mass balance observable.

Discrete state (:class:`Mode`): the sector index j of (3.5), which chamber drives
(the one whose valve is on supply; unchanged when neither or both are) and whether the
rotor is stuck by stiction.

The equations, with the differences from the printed paper:

- (3.15) is garbled in print; the energy balance of a chamber with inflow enthalpy at
  T_s is w = (P dV/dt + V (dP/dt) / k) / (R T_s), which gives (3.16)/(3.17):
  dP/dt = (k R T_s w - k P dV/dt) / V.
- The torque is M = (P_a - P_b) dV_a/dphi. This is (3.20) evaluated with the
  sector-local angle psi; the printed (3.20)/(3.21) use the global angle phi, with
  which the motor stalls near phi = 144 deg for every N. With psi, mechanical power
  equals the gas power (P_a - P_b) dV_a/dt.
- Friction is stick/slip (see :mod:`airmotor_sim.friction`), and an external load
  torque (N m, positive in the positive joint direction) acts on the rotor.
- At a vane passage (or a change of driving chamber) V_a and V_b jump by the volume of
  a cell. ``vane_transition = 'paper'`` keeps both pressures continuous, as the paper
  does, which destroys (P_a - P_b) dV of internal energy at each passage (the moved
  gas no longer shows in the pressures);
  ``'conservative'`` moves the cell's gas with it: the donor keeps its pressure and the
  receiver's pressure becomes the volume-weighted mix, conserving mass and energy.
- ``volume_model = 'fourier'`` replaces V_a, V_b and dV_a/dphi by the series
  (5.1)-(5.4) of Section V (:mod:`airmotor_sim.fourier`), as the paper does: no
  sectors, so no vane passages and no volume jumps; dV_a/dt is (5.3) times omega.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from airmotor_sim import flow, fourier, friction, geometry
from airmotor_sim.flow import Valve
from airmotor_sim.fourier import FourierChambers
from airmotor_sim.friction import StickSlipFriction
from airmotor_sim.geometry import ChamberGeometry
from airmotor_sim.jit import kernel
from airmotor_sim.params import MotorParams

PHI, OMEGA, P_A, P_B, M_A, M_B, M_SUPPLIED, M_EXHAUSTED = range(8)
STATE_SIZE = 8

Vector = tuple[float, ...]

#: Layout of the thermodynamic, inertial and model-option constants tuple.
TH_K, TH_KRT, TH_INV_INERTIA, TH_CONSERVATIVE, TH_FOURIER, TH_VANES = range(6)
#: The model's constants: (geometry, valve A, valve B, friction, thermodynamics) tuples
#: and the Fourier coefficient array of :class:`~airmotor_sim.fourier.FourierChambers`.
Constants = tuple


@dataclass(frozen=True)
class ValveCommand:
    """Inputs of the motor, held constant over an integration interval.

    Attributes
    ----------
    valve_a, valve_b : float
        Signed spool displacements X_a, X_b in m (the paper's u1, u2): > 0 supply,
        < 0 exhaust, 0 closed.
    load_torque : float
        External torque on the rotor in N m, positive in the positive joint direction.
    """

    valve_a: float = 0.0
    valve_b: float = 0.0
    load_torque: float = 0.0


@dataclass(frozen=True)
class Mode:
    """Discrete state of the hybrid model.

    Attributes
    ----------
    sector : int
        Sector index j the chamber volumes belong to.
    a_drives : bool
        True while chamber A is the driving chamber.
    stuck : bool
        True while stiction holds the rotor at rest.
    """

    sector: int
    a_drives: bool
    stuck: bool


@dataclass(frozen=True)
class MotorState:
    """Complete state of the motor at time ``t``.

    Attributes
    ----------
    t : float
        Simulated time in s.
    x : tuple of float
        Continuous state, ordered as the module constants PHI ... M_EXHAUSTED.
    mode : Mode
        Discrete state.
    """

    t: float
    x: Vector
    mode: Mode

    @property
    def phi(self) -> float:
        """Rotor angle in rad, unwrapped."""
        return self.x[PHI]

    @property
    def omega(self) -> float:
        """Rotor speed in rad/s."""
        return self.x[OMEGA]

    @property
    def p_a(self) -> float:
        """Absolute pressure of chamber A in Pa."""
        return self.x[P_A]

    @property
    def p_b(self) -> float:
        """Absolute pressure of chamber B in Pa."""
        return self.x[P_B]

    def is_finite(self) -> bool:
        """Return True if every continuous state is finite and both pressures positive."""
        return (all(math.isfinite(v) for v in self.x)
                and self.x[P_A] > 0.0 and self.x[P_B] > 0.0)


@dataclass(frozen=True)
class MotorOutputs:
    """Quantities derived from a state and the inputs, for publishing and logging.

    Attributes
    ----------
    v_a, v_b : float
        Chamber volumes in m^3.
    dva_dphi : float
        dV_a/dphi in m^3/rad.
    torque : float
        Drive torque M = (P_a - P_b) dV_a/dphi in N m.
    mdot_a, mdot_b : float
        Mass flows into the chambers in kg/s.
    """

    v_a: float
    v_b: float
    dva_dphi: float
    torque: float
    mdot_a: float
    mdot_b: float


@kernel
def driving_chamber_k(valve_a: float, valve_b: float, a_drives: bool) -> bool:
    """Return True if A drives: the chamber on supply drives; if neither or both, no change."""
    a_on_supply = valve_a > 0.0
    if a_on_supply != (valve_b > 0.0):
        return a_on_supply
    return a_drives


def driving_chamber(command: ValveCommand, a_drives: bool) -> bool:
    """Return True if chamber A drives under ``command``.

    The driving chamber is the one whose valve connects it to supply; when neither or
    both do, it stays what it was.

    Parameters
    ----------
    command : ValveCommand
        The valve inputs.
    a_drives : bool
        Which chamber drove before.

    Returns
    -------
    bool
        True if A drives, False if B drives.
    """
    return driving_chamber_k(command.valve_a, command.valve_b, a_drives)


@kernel
def chamber_volumes_k(c: Constants, phi: float, sector: int,
                      a_drives: bool) -> tuple[float, float, float]:
    """Return V_a, V_b, dV_a/dphi of the selected volume model (exact or Fourier)."""
    if c[4][TH_FOURIER] != 0.0:
        return fourier.series_volumes(c[5], c[4][TH_VANES], c[0][geometry.G_TOTAL_VOLUME],
                                      phi, a_drives)
    return geometry.volumes(c[0], phi, sector, a_drives)


@kernel
def chamber_sector_k(c: Constants, phi: float, a_drives: bool) -> int:
    """Return the sector index of phi; always 0 in the Fourier model (no sectors)."""
    if c[4][TH_FOURIER] != 0.0:
        return 0
    return geometry.sector_of(c[0], phi, a_drives)


@kernel
def applied_torque_k(c: Constants, x: Vector, sector: int, a_drives: bool,
                     load_torque: float) -> float:
    """Return drive torque M = (P_a - P_b) dV_a/dphi plus the load torque, in N m."""
    slope = chamber_volumes_k(c, x[PHI], sector, a_drives)[2]
    return (x[P_A] - x[P_B]) * slope + load_torque


@kernel
def motion_direction_k(c: Constants, x: Vector, sector: int, a_drives: bool,
                       load_torque: float) -> float:
    """Return +1 or -1, the direction the rotor moves (or, at rest, starts to move) in."""
    if x[OMEGA] != 0.0:
        return math.copysign(1.0, x[OMEGA])
    return math.copysign(1.0, applied_torque_k(c, x, sector, a_drives, load_torque))


@kernel
def stuck_k(c: Constants, x: Vector, sector: int, a_drives: bool, load_torque: float) -> bool:
    """Return True if the rotor is at rest and stiction holds it."""
    return x[OMEGA] == 0.0 and friction.holds(
        c[3], applied_torque_k(c, x, sector, a_drives, load_torque))


@kernel
def derivatives_k(c: Constants, x: Vector, sector: int, a_drives: bool, stuck: bool,
                  direction: float, valve_a: float, valve_b: float,
                  load_torque: float) -> Vector:
    """Return dx/dt; see :meth:`AirMotorModel.derivatives` (``direction``: of motion)."""
    th = c[4]
    phi, omega, p_a, p_b = x[PHI], x[OMEGA], x[P_A], x[P_B]
    v_a, v_b, slope = chamber_volumes_k(c, phi, sector, a_drives)
    w_a = flow.mass_flow(c[1], valve_a, p_a)
    w_b = flow.mass_flow(c[2], valve_b, p_b)
    if stuck:
        dphi = 0.0
        domega = 0.0
    else:
        applied = (p_a - p_b) * slope + load_torque
        dphi = omega
        domega = (applied - friction.sliding_torque(c[3], omega, direction)) \
            * th[TH_INV_INERTIA]
    dva_dt = slope * dphi
    k, krt = th[TH_K], th[TH_KRT]
    dp_a = (krt * w_a - k * p_a * dva_dt) / v_a          # (3.16)
    dp_b = (krt * w_b + k * p_b * dva_dt) / v_b          # (3.17), dV_b = -dV_a (3.8)
    supplied = 0.0
    exhausted = 0.0
    if valve_a > 0.0:
        supplied += w_a
    elif valve_a < 0.0:
        exhausted -= w_a
    if valve_b > 0.0:
        supplied += w_b
    elif valve_b < 0.0:
        exhausted -= w_b
    return (dphi, domega, dp_a, dp_b, w_a, w_b, supplied, exhausted)


@kernel
def volume_jump_k(c: Constants, x: Vector, old_sector: int, old_a_drives: bool,
                  new_sector: int, new_a_drives: bool) -> Vector:
    """Return the state after the volumes jump; see :meth:`AirMotorModel.volume_jump`."""
    phi = x[PHI]
    v_a0, v_b0, _ = chamber_volumes_k(c, phi, old_sector, old_a_drives)
    v_a1, v_b1, _ = chamber_volumes_k(c, phi, new_sector, new_a_drives)
    p_a, p_b, m_a, m_b = x[P_A], x[P_B], x[M_A], x[M_B]
    conservative = c[4][TH_CONSERVATIVE] != 0.0
    # The cell's gas goes with the cell, at the donor's density, in both treatments; the
    # 'paper' treatment leaves both pressures as they were.
    if v_a1 < v_a0:
        cell = v_a0 - v_a1
        moved = m_a * cell / v_a0
        m_a, m_b = m_a - moved, m_b + moved
        if conservative:
            p_b = (p_b * v_b0 + p_a * cell) / v_b1
    else:
        cell = v_b0 - v_b1
        moved = m_b * cell / v_b0
        m_a, m_b = m_a + moved, m_b - moved
        if conservative:
            p_a = (p_a * v_a0 + p_b * cell) / v_a1
    return (phi, x[OMEGA], p_a, p_b, m_a, m_b, x[M_SUPPLIED], x[M_EXHAUSTED])


@kernel
def pressure_stiffness_k(c: Constants, x: Vector, v_a: float, v_b: float, valve_a: float,
                         valve_b: float) -> float:
    """Return k R T_s |dw/dP| / V, the larger pressure eigenvalue magnitude, in 1/s."""
    return c[4][TH_KRT] * max(flow.flow_slope(c[1], valve_a, x[P_A]) / v_a,
                              flow.flow_slope(c[2], valve_b, x[P_B]) / v_b)


#: Placeholder coefficient array of the exact volume model (same type as a series').
_NO_SERIES = np.zeros((2, 4, 1))


class AirMotorModel:
    """The N-vane air motor model of Luo, Wang et al. (WCE 2008), corrected.

    Parameters
    ----------
    params : MotorParams
        A validated parameter set.
    """

    def __init__(self, params: MotorParams) -> None:
        self.params = params
        self.geometry = ChamberGeometry(params)
        #: The volume model selected by ``params.volume_model``: the exact piecewise
        #: volumes (the geometry itself) or the continuous series of Section V. Both
        #: give ``volumes(phi, sector, a_drives)`` and ``sector_of(phi, a_drives)``;
        #: ``has_sectors`` says whether vane passages exist.
        self.chambers = (self.geometry if params.volume_model == 'exact'
                         else FourierChambers(params))
        self.valve_a = Valve(params, params.port_width_a)
        self.valve_b = Valve(params, params.port_width_b)
        self.friction = StickSlipFriction(params)
        self.conservative = params.vane_transition == 'conservative'
        self._rt = params.gas_constant * params.supply_temperature
        series = self.chambers.has_sectors is False
        thermo = (params.heat_capacity_ratio, params.heat_capacity_ratio * self._rt,
                  1.0 / params.inertia, 1.0 if self.conservative else 0.0,
                  1.0 if series else 0.0, float(params.vanes))
        coefficients = self.chambers.coefficients if series else _NO_SERIES
        #: The constants the kernel functions take.
        self.constants: Constants = (self.geometry.constants, self.valve_a.constants,
                                     self.valve_b.constants, self.friction.constants, thermo,
                                     coefficients)

    def initial_state(self, t: float = 0.0) -> MotorState:
        """Return the state at start or after a reset, valves closed.

        Parameters
        ----------
        t : float
            Simulated time of the state in s.

        Returns
        -------
        MotorState
            The state from ``initial_angle``, ``initial_velocity`` and the initial
            pressures, chamber A driving; chamber masses from P V / (R T_s).
        """
        p = self.params
        a_drives = True
        sector = self.chambers.sector_of(p.initial_angle, a_drives)
        v_a, v_b, _ = self.chambers.volumes(p.initial_angle, sector, a_drives)
        p_a, p_b = p.start_pressure_a, p.start_pressure_b
        x = (p.initial_angle, p.initial_velocity, p_a, p_b,
             p_a * v_a / self._rt, p_b * v_b / self._rt, 0.0, 0.0)
        mode = Mode(sector, a_drives, stuck=False)
        return MotorState(t, x, self.settle_mode(x, mode, ValveCommand()))

    def applied_torque(self, x: Vector, mode: Mode, command: ValveCommand) -> float:
        """Return drive torque plus load torque in N m (friction not included)."""
        return applied_torque_k(self.constants, x, mode.sector, mode.a_drives,
                                command.load_torque)

    def settle_mode(self, x: Vector, mode: Mode, command: ValveCommand) -> Mode:
        """Return the stiction mode a state at ``omega = 0`` is in.

        Parameters
        ----------
        x : tuple of float
            Continuous state.
        mode : Mode
            Current discrete state.
        command : ValveCommand
            Current inputs (the load torque matters).

        Returns
        -------
        Mode
            ``mode`` with ``stuck`` set: a rotor at rest sticks when friction holds it;
            a moving rotor never sticks.
        """
        stuck = stuck_k(self.constants, x, mode.sector, mode.a_drives, command.load_torque)
        if stuck == mode.stuck:
            return mode
        return Mode(mode.sector, mode.a_drives, stuck)

    def derivatives(self, x: Vector, mode: Mode, command: ValveCommand) -> Vector:
        """Return dx/dt, the state equations of Section III as corrected.

        Parameters
        ----------
        x : tuple of float
            Continuous state (PHI ... M_EXHAUSTED).
        mode : Mode
            Discrete state, held over the evaluation.
        command : ValveCommand
            Valve and load inputs.

        Returns
        -------
        tuple of float
            Time derivatives of the eight continuous states.
        """
        direction = motion_direction_k(self.constants, x, mode.sector, mode.a_drives,
                                       command.load_torque)
        return derivatives_k(self.constants, x, mode.sector, mode.a_drives, mode.stuck,
                             direction, command.valve_a, command.valve_b, command.load_torque)

    def outputs(self, state: MotorState, command: ValveCommand) -> MotorOutputs:
        """Return volumes, torque and mass flows of a state under ``command``.

        Parameters
        ----------
        state : MotorState
            The state.
        command : ValveCommand
            The inputs.

        Returns
        -------
        MotorOutputs
            Derived quantities in SI units.
        """
        x, mode = state.x, state.mode
        v_a, v_b, slope = self.chambers.volumes(x[PHI], mode.sector, mode.a_drives)
        return MotorOutputs(
            v_a=v_a, v_b=v_b, dva_dphi=slope, torque=(x[P_A] - x[P_B]) * slope,
            mdot_a=self.valve_a.mass_flow(command.valve_a, x[P_A]),
            mdot_b=self.valve_b.mass_flow(command.valve_b, x[P_B]))

    def volume_jump(self, x: Vector, old: Mode, new: Mode) -> Vector:
        """Apply the jump of V_a, V_b when the volumes change from ``old`` to ``new``.

        Used at a vane passage (new sector) and at a change of driving chamber, both at
        fixed phi.

        Parameters
        ----------
        x : tuple of float
            Continuous state just before the jump.
        old, new : Mode
            Discrete state before and after.

        Returns
        -------
        tuple of float
            The continuous state just after the jump. The cell's gas moves with the
            cell at the donor's density (m_a + m_b is conserved in both treatments).
            With ``'paper'`` the pressures are unchanged; with ``'conservative'`` the
            receiver's pressure mixes in the cell's gas at the donor's pressure, which
            conserves P_a V_a + P_b V_b (internal energy) exactly.
        """
        return volume_jump_k(self.constants, x, old.sector, old.a_drives, new.sector,
                             new.a_drives)

    def pressure_stiffness(self, state: MotorState, command: ValveCommand) -> float:
        """Return the pressure eigenvalue magnitude k R T_s |dw/dP| / V in 1/s.

        Parameters
        ----------
        state : MotorState
            The state.
        command : ValveCommand
            The valve inputs.

        Returns
        -------
        float
            The larger of the two chambers' values; explicit integrators keep its
            product with the step size inside their stability region.
        """
        x, mode = state.x, state.mode
        v_a, v_b, _ = self.chambers.volumes(x[PHI], mode.sector, mode.a_drives)
        return pressure_stiffness_k(self.constants, x, v_a, v_b, command.valve_a,
                                    command.valve_b)
