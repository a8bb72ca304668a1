"""The air motor as a hybrid dynamical system: state, inputs, right-hand side, jumps.

Continuous state (the paper's x1..x4, mass bookkeeping, the valve spools), in this order:

    phi, omega, p_a, p_b, m_a, m_b, m_supplied, m_exhausted,
    spool_a, spool_a_rate, spool_b, spool_b_rate

- x1 = phi (rad), x2 = omega (rad/s), x3 = P_a, x4 = P_b (absolute Pa).
- m_a, m_b: gas mass in each chamber (kg), integrated from the mass flows, and the
  mass drawn from the supply and given to the exhaust (kg). They do not feed back into
  the paper's dynamics; they make air consumption and the mass balance observable (in
  the energy model, ``thermal_model: energy``, the chamber masses set the temperatures).
- the spool displacements (m) and velocities (m/s) of valves A and B: with ideal valves
  (``valve_bandwidth: 0``, the paper) they are the commands, with spool dynamics they
  follow them.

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
- Friction is stick/slip (see :mod:`airmotor_sim.physics.friction`), and an external load
  torque (N m, positive in the positive joint direction) acts on the rotor.
- At a vane passage (or a change of driving chamber) V_a and V_b jump by the volume of
  a cell. ``vane_transition = 'paper'`` keeps both pressures continuous, as the paper
  does, which destroys (P_a - P_b) dV of internal energy at each passage (the moved
  gas no longer shows in the pressures);
  ``'conservative'`` moves the cell's gas with it: the donor keeps its pressure and the
  receiver's pressure becomes the volume-weighted mix, conserving mass and energy.
- ``volume_model = 'fourier'`` replaces V_a, V_b and dV_a/dphi by the series
  (5.1)-(5.4) of Section V (:mod:`airmotor_sim.physics.fourier`), as the paper does: no
  sectors, so no vane passages and no volume jumps; dV_a/dt is (5.3) times omega.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from airmotor_sim.physics import flow, fourier, friction, geometry
from airmotor_sim.physics.flow import Valve
from airmotor_sim.physics.fourier import FourierChambers
from airmotor_sim.physics.geometry import ChamberGeometry
from airmotor_sim.physics.jit import kernel
from airmotor_sim.physics.params import MotorParams

PHI, OMEGA, P_A, P_B, M_A, M_B, M_SUPPLIED, M_EXHAUSTED = range(8)
#: The valve spools' positions (m) and velocities (m/s), after the paper's states.
SPOOL_A, SPOOL_A_RATE, SPOOL_B, SPOOL_B_RATE = range(8, 12)
#: Length of the continuous state.
STATE_SIZE = 12
#: Each valve's spool position and velocity slots, by the valve's letter.
_SPOOL_SLOTS = {'a': (SPOOL_A, SPOOL_A_RATE), 'b': (SPOOL_B, SPOOL_B_RATE)}

Vector = tuple[float, ...]

#: Slots of the model's constants tuple (:attr:`AirMotorModel.constants`): the
#: geometry, valve A, valve B, friction and thermodynamic tuples, the Fourier
#: coefficient array, and the chambers' leakage and dead volumes. Plain integers:
#: numba folds them into the compiled code.
C_GEOMETRY, C_VALVE_A, C_VALVE_B, C_FRICTION, C_THERMO, C_SERIES, C_CHAMBERS, C_SPOOLS = \
    range(8)
#: Slots of the spools' tuple (``c[C_SPOOLS]``): the spool's natural angular frequency
#: 2 pi f in rad/s (0: ideal valves), its damping ratio (0: first order) and the stroke
#: limit in m.
SP_OMEGA, SP_DAMPING, SP_LIMIT = range(3)
#: Slots of the chambers' tuple (``c[C_CHAMBERS]``): leakage conductances in
#: kg/(s Pa), dead volumes in m^3, the exhaust pressure the external leakage goes to, and
#: the conductance of an injected leak of chamber A to the exhaust (the ``leak`` fault of
#: motor_node, 0 otherwise; :meth:`AirMotorModel.disturbed`).
CH_INTERNAL_LEAKAGE, CH_EXTERNAL_LEAKAGE, CH_DEAD_A, CH_DEAD_B, CH_EXHAUST, CH_LEAK_A = \
    range(6)
#: Slots of the thermodynamic, inertial and model-option tuple (``c[C_THERMO]``).
(TH_K, TH_KRT, TH_INV_INERTIA, TH_CONSERVATIVE, TH_FOURIER, TH_VANES, TH_ENERGY,
 TH_GAS_CONSTANT, TH_SUPPLY_TEMPERATURE, TH_HEAT_TRANSFER, TH_WALL_TEMPERATURE) = range(11)
#: The model's constants: (geometry, valve A, valve B, friction, thermodynamics) tuples
#: and the Fourier coefficient array of :class:`~airmotor_sim.physics.fourier.FourierChambers`.
Constants = tuple

#: Event kinds: of the rotor, and a spool reaching its end stop (second-order spools).
PASSAGE_UP, PASSAGE_DOWN, ZERO_SPEED, BREAKAWAY, SPOOL_A_STOP, SPOOL_B_STOP = range(6)
#: The rotor's kinds armed while it slides, and while it is stuck.
SLIDING_EVENTS = (PASSAGE_UP, PASSAGE_DOWN, ZERO_SPEED)
STUCK_EVENTS = (BREAKAWAY,)
#: The spools' end stops, armed in every mode.
SPOOL_EVENTS = (SPOOL_A_STOP, SPOOL_B_STOP)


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
        Continuous state, ordered as the module constants PHI ... SPOOL_B_RATE.
    mode : Mode
        Discrete state.
    """

    t: float
    x: Vector
    mode: Mode

    def __post_init__(self) -> None:
        if len(self.x) != STATE_SIZE:
            raise ValueError(f'a motor state has {STATE_SIZE} continuous values '
                             f'(PHI ... SPOOL_B_RATE), not {len(self.x)}')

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
        Chamber volumes in m^3 (with the dead volumes).
    dva_dphi : float
        dV_a/dphi in m^3/rad.
    torque : float
        Drive torque M = (P_a - P_b) dV_a/dphi in N m.
    mdot_a, mdot_b : float
        Mass flows through the valves into the chambers in kg/s (leakage not included).
    temperature_a, temperature_b : float
        Gas temperatures P V / (m R) in K (see :func:`chamber_temperatures_k`).
    spool_a, spool_b : float
        Spool displacements in m (the commands with ideal valves).
    """

    v_a: float
    v_b: float
    dva_dphi: float
    torque: float
    mdot_a: float
    mdot_b: float
    temperature_a: float
    temperature_b: float
    spool_a: float
    spool_b: float


@kernel
def driving_chamber_k(valve_a: float, valve_b: float, a_drives: bool) -> bool:
    """Return True if A drives: the chamber on supply drives; if neither or both, no change."""
    a_on_supply = valve_a > 0.0
    if a_on_supply != (valve_b > 0.0):
        return a_on_supply
    return a_drives


@kernel
def chamber_volumes_k(c: Constants, phi: float, sector: int,
                      a_drives: bool) -> tuple[float, float, float]:
    """Return V_a, V_b, dV_a/dphi of the selected volume model (exact or Fourier).

    The dead volumes between valve and chamber are part of V_a and V_b (they add gas
    capacity, not displacement: dV_a/dphi is the model's).
    """
    if c[C_THERMO][TH_FOURIER] != 0.0:
        v_a, v_b, slope = fourier.series_volumes(c[C_SERIES], c[C_THERMO][TH_VANES],
                                                 c[C_GEOMETRY][geometry.G_TOTAL_VOLUME],
                                                 phi, a_drives)
    else:
        v_a, v_b, slope = geometry.volumes(c[C_GEOMETRY], phi, sector, a_drives)
    chambers = c[C_CHAMBERS]
    return v_a + chambers[CH_DEAD_A], v_b + chambers[CH_DEAD_B], slope


@kernel
def chamber_sector_k(c: Constants, phi: float, a_drives: bool) -> int:
    """Return the sector index of phi; always 0 in the Fourier model (no sectors)."""
    if c[C_THERMO][TH_FOURIER] != 0.0:
        return 0
    return geometry.sector_of(c[C_GEOMETRY], phi, a_drives)


@kernel
def applied_torque_k(c: Constants, x: Vector, sector: int, a_drives: bool,
                     load_torque: float) -> float:
    """Return drive torque M = (P_a - P_b) dV_a/dphi plus the load torque, in N m."""
    slope = chamber_volumes_k(c, x[PHI], sector, a_drives)[2]
    # (3.20) at psi: (x_a^2 - r^2) L/2 with x_a of (3.4) is dV_a/dphi of (3.7).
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
        c[C_FRICTION], applied_torque_k(c, x, sector, a_drives, load_torque))


@kernel
def chamber_temperatures_k(c: Constants, x: Vector, v_a: float,
                           v_b: float) -> tuple[float, float]:
    """Return the gas temperatures T = P V / (m R) of chambers A and B in K.

    Exact in the energy model, where the masses are part of the dynamics; in the
    paper's model (fixed T_s in the pressure equations) they are what the masses imply.
    """
    r = c[C_THERMO][TH_GAS_CONSTANT]
    return x[P_A] * v_a / (x[M_A] * r), x[P_B] * v_b / (x[M_B] * r)


@kernel
def valve_flows_k(c: Constants, x: Vector, v_a: float, v_b: float, valve_a: float,
                  valve_b: float) -> tuple[float, float]:
    """Return the mass flows through valves A and B into their chambers, kg/s.

    (3.13) or ISO 6358 with the supply temperature upstream; in the energy model a
    chamber that is upstream (flow out) sets the temperature: the conductance scales
    with 1 / sqrt(T_upstream).
    """
    w_a = flow.mass_flow(c[C_VALVE_A], valve_a, x[P_A])                # (3.12)
    w_b = flow.mass_flow(c[C_VALVE_B], valve_b, x[P_B])
    th = c[C_THERMO]
    if th[TH_ENERGY] != 0.0 and (w_a < 0.0 or w_b < 0.0):
        t_a, t_b = chamber_temperatures_k(c, x, v_a, v_b)
        if w_a < 0.0:
            w_a *= math.sqrt(th[TH_SUPPLY_TEMPERATURE] / t_a)
        if w_b < 0.0:
            w_b *= math.sqrt(th[TH_SUPPLY_TEMPERATURE] / t_b)
    return w_a, w_b


@kernel
def spool_positions_k(c: Constants, x: Vector, valve_a: float,
                      valve_b: float) -> tuple[float, float]:
    """Return the spool displacements the flow sees: the commands of ideal valves, the
    spool states with spool dynamics (``valve_bandwidth`` > 0)."""
    if c[C_SPOOLS][SP_OMEGA] > 0.0:
        return x[SPOOL_A], x[SPOOL_B]
    return valve_a, valve_b


@kernel
def spool_rates_k(c: Constants, x: Vector, valve_a: float,
                  valve_b: float) -> tuple[float, float, float, float]:
    """Return d/dt of the spool states (SPOOL_A ... SPOOL_B_RATE); zeros for ideal valves.

    Spool dynamics (not in the paper): the spool follows the command, clamped to its
    stroke, through a first-order lag of bandwidth omega or, with a damping ratio
    zeta > 0, the second-order x'' = omega^2 (X - x) - 2 zeta omega x', which would
    overshoot the stroke but for the end stops (SPOOL_A_STOP, SPOOL_B_STOP).
    """
    spools = c[C_SPOOLS]
    rate_a = rate_b = accel_a = accel_b = 0.0
    if spools[SP_OMEGA] > 0.0:
        omega_n, limit = spools[SP_OMEGA], spools[SP_LIMIT]
        error_a = min(max(valve_a, -limit), limit) - x[SPOOL_A]
        error_b = min(max(valve_b, -limit), limit) - x[SPOOL_B]
        if spools[SP_DAMPING] > 0.0:
            rate_a, rate_b = x[SPOOL_A_RATE], x[SPOOL_B_RATE]
            damping = 2.0 * spools[SP_DAMPING] * omega_n
            accel_a = omega_n * omega_n * error_a - damping * rate_a
            accel_b = omega_n * omega_n * error_b - damping * rate_b
        else:
            rate_a, rate_b = omega_n * error_a, omega_n * error_b
    return rate_a, accel_a, rate_b, accel_b


@kernel
def outputs_k(c: Constants, x: Vector, sector: int, a_drives: bool, valve_a: float,
              valve_b: float) -> tuple[float, float, float, float, float, float, float,
                                       float, float]:
    """Return V_a, V_b, dV_a/dphi, the spool displacements, the valve mass flows and the
    chamber temperatures of a state (:meth:`AirMotorModel.outputs`, in one call)."""
    v_a, v_b, slope = chamber_volumes_k(c, x[PHI], sector, a_drives)
    spool_a, spool_b = spool_positions_k(c, x, valve_a, valve_b)
    mdot_a, mdot_b = valve_flows_k(c, x, v_a, v_b, spool_a, spool_b)
    t_a, t_b = chamber_temperatures_k(c, x, v_a, v_b)
    return v_a, v_b, slope, spool_a, spool_b, mdot_a, mdot_b, t_a, t_b


@kernel
def _enthalpy_flow(flow_in: float, own_temperature: float, other_temperature: float) -> float:
    """Return T w of a flow into a chamber: the other side's temperature when it comes
    in (flow_in > 0), the chamber's own when it leaves."""
    return flow_in * (other_temperature if flow_in > 0.0 else own_temperature)


@kernel
def air_drawn_k(valve_a: float, valve_b: float, w_a: float,
                w_b: float) -> tuple[float, float]:
    """Return the mass flows (kg/s) from the supply and to the exhaust through the
    valves, whose flows into the chambers are w_a, w_b at spool positions valve_a,
    valve_b."""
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
    return supplied, exhausted


@kernel
def derivatives_k(c: Constants, x: Vector, sector: int, a_drives: bool, stuck: bool,
                  direction: float, valve_a: float, valve_b: float,
                  load_torque: float) -> Vector:
    """Return dx/dt; see :meth:`AirMotorModel.derivatives` (``direction``: of motion)."""
    th = c[C_THERMO]
    phi, omega, p_a, p_b = x[PHI], x[OMEGA], x[P_A], x[P_B]
    v_a, v_b, slope = chamber_volumes_k(c, phi, sector, a_drives)
    rate_a, accel_a, rate_b, accel_b = spool_rates_k(c, x, valve_a, valve_b)
    valve_a, valve_b = spool_positions_k(c, x, valve_a, valve_b)
    w_a, w_b = valve_flows_k(c, x, v_a, v_b, valve_a, valve_b)
    if stuck:
        dphi = 0.0
        domega = 0.0
    else:
        applied = (p_a - p_b) * slope + load_torque                # (3.20)
        dphi = omega
        # (3.18) solved for the acceleration, which is (3.21) with friction and load.
        domega = (applied - friction.sliding_torque(c[C_FRICTION], omega, direction)) \
            * th[TH_INV_INERTIA]
    # Leakage (not in the paper): laminar, w = conductance * pressure difference, from A
    # to B past the vanes and side plates and from each chamber to the exhaust.
    chambers = c[C_CHAMBERS]
    leak_ab = chambers[CH_INTERNAL_LEAKAGE] * (p_a - p_b)
    # An injected leak of A (a fault, not in the paper) is one more path to the exhaust.
    leak_a = (chambers[CH_EXTERNAL_LEAKAGE] + chambers[CH_LEAK_A]) * (p_a - chambers[CH_EXHAUST])
    leak_b = chambers[CH_EXTERNAL_LEAKAGE] * (p_b - chambers[CH_EXHAUST])
    into_a = w_a - leak_ab - leak_a
    into_b = w_b + leak_ab - leak_b
    dva_dt = slope * dphi
    k, krt = th[TH_K], th[TH_KRT]        # from the energy balance (3.15), corrected above
    if th[TH_ENERGY] != 0.0:
        # The energy balance of each chamber with the enthalpy of every flow at its
        # upstream temperature and wall heat transfer (docs/model.md, "Gas
        # temperature"): dU/dt = c_p sum(T w) + Q - P dV/dt with U = P V / (k - 1).
        t_a, t_b = chamber_temperatures_k(c, x, v_a, v_b)
        t_s, t_w = th[TH_SUPPLY_TEMPERATURE], th[TH_WALL_TEMPERATURE]
        enthalpy_a = (_enthalpy_flow(w_a, t_a, t_s) - _enthalpy_flow(leak_ab, t_b, t_a)
                      - _enthalpy_flow(leak_a, t_s, t_a))
        enthalpy_b = (_enthalpy_flow(w_b, t_b, t_s) + _enthalpy_flow(leak_ab, t_b, t_a)
                      - _enthalpy_flow(leak_b, t_s, t_b))
        kr, heat = k * th[TH_GAS_CONSTANT], th[TH_HEAT_TRANSFER] * (k - 1.0)
        dp_a = (kr * enthalpy_a + heat * (t_w - t_a) - k * p_a * dva_dt) / v_a
        dp_b = (kr * enthalpy_b + heat * (t_w - t_b) + k * p_b * dva_dt) / v_b
    else:
        dp_a = (krt * into_a - k * p_a * dva_dt) / v_a   # (3.16)
        dp_b = (krt * into_b + k * p_b * dva_dt) / v_b   # (3.17), dV_b = -dV_a (3.8)
    supplied, exhausted = air_drawn_k(valve_a, valve_b, w_a, w_b)
    # External leakage ends in the exhaust too (negative if a chamber is below it).
    return (dphi, domega, dp_a, dp_b, into_a, into_b, supplied, exhausted + leak_a + leak_b,
            rate_a, accel_a, rate_b, accel_b)


@kernel
def volume_jump_k(c: Constants, x: Vector, old_sector: int, old_a_drives: bool,
                  new_sector: int, new_a_drives: bool) -> Vector:
    """Return the state after the volumes jump; see :meth:`AirMotorModel.volume_jump`."""
    phi = x[PHI]
    v_a0, v_b0, _ = chamber_volumes_k(c, phi, old_sector, old_a_drives)
    v_a1, v_b1, _ = chamber_volumes_k(c, phi, new_sector, new_a_drives)
    p_a, p_b, m_a, m_b = x[P_A], x[P_B], x[M_A], x[M_B]
    conservative = c[C_THERMO][TH_CONSERVATIVE] != 0.0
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
    return (phi, x[OMEGA], p_a, p_b, m_a, m_b, x[M_SUPPLIED], x[M_EXHAUSTED], x[SPOOL_A],
            x[SPOOL_A_RATE], x[SPOOL_B], x[SPOOL_B_RATE])


@kernel
def valve_flow_rate_k(c: Constants, x: Vector, v_a: float, v_b: float, valve_a: float,
                      valve_b: float) -> float:
    """Return k R T_s |dw/dP| / V of the valve flow, the larger of the two chambers', 1/s.

    The pressure equation's own rate through its valve: largest on the laminar band,
    where a chamber settles at its port pressure.
    """
    return c[C_THERMO][TH_KRT] * max(flow.flow_slope(c[C_VALVE_A], valve_a, x[P_A]) / v_a,
                                     flow.flow_slope(c[C_VALVE_B], valve_b, x[P_B]) / v_b)


@kernel
def leakage_rate_k(c: Constants, v_a: float, v_b: float) -> float:
    """Return k R T_s (2 g_internal + g_external) / V of the leakage, the larger chamber's,
    in 1/s: a bound of the rate at which leakage levels the pressures (the internal
    leakage couples the chambers with k R T_s g_internal (1/V_a + 1/V_b))."""
    chambers = c[C_CHAMBERS]
    conductance = 2.0 * chambers[CH_INTERNAL_LEAKAGE] + chambers[CH_EXTERNAL_LEAKAGE]
    return c[C_THERMO][TH_KRT] * conductance / min(v_a, v_b)


@kernel
def wall_heat_rate_k(c: Constants, x: Vector) -> float:
    """Return h A (k - 1) / (m R) of the energy model's wall heat exchange, the larger
    chamber's, in 1/s (the temperature relaxes at that rate); 0 in the paper's model."""
    th = c[C_THERMO]
    if th[TH_ENERGY] == 0.0:
        return 0.0
    heat = th[TH_HEAT_TRANSFER] * (th[TH_K] - 1.0) / th[TH_GAS_CONSTANT]
    return max(heat / x[M_A], heat / x[M_B])


@kernel
def spool_rate_k(c: Constants) -> float:
    """Return the spools' fastest eigenvalue in 1/s: 2 pi f (first order, or second order
    up to critical damping), about 2 zeta 2 pi f when overdamped; 0 for ideal valves."""
    spools = c[C_SPOOLS]
    return spools[SP_OMEGA] * max(1.0, 2.0 * spools[SP_DAMPING])


@kernel
def pressure_stiffness_k(c: Constants, x: Vector, v_a: float, v_b: float, valve_a: float,
                         valve_b: float) -> float:
    """Return the fastest rate of the chamber gas and the valves in state x, in 1/s.

    The largest of :func:`valve_flow_rate_k`, :func:`leakage_rate_k`,
    :func:`wall_heat_rate_k` and :func:`spool_rate_k`: the node's RK4 keeps its step
    within its stability limit for it. :meth:`AirMotorModel.fast_rates` evaluates the
    same four at their worst over the states a motor can be in.
    """
    return max(valve_flow_rate_k(c, x, v_a, v_b, valve_a, valve_b),
               leakage_rate_k(c, v_a, v_b), wall_heat_rate_k(c, x), spool_rate_k(c))


@kernel
def guard(c: Constants, kind: int, x: Vector, sector: int, a_drives: bool, direction: float,
          load: float) -> float:
    """Return the guard of an event: negative before it, crossing zero upwards at it.

    Parameters
    ----------
    c : tuple
        Model constants.
    kind : int
        PASSAGE_UP or PASSAGE_DOWN (phi leaves the sector), ZERO_SPEED (a sliding rotor
        reaches omega = 0 moving in ``direction``), BREAKAWAY (a stuck rotor's applied
        torque exceeds M_c), SPOOL_A_STOP or SPOOL_B_STOP (a second-order spool reaches
        its stroke moving outward; never for ideal or first-order spools, which stay
        within the clamped command).
    x : tuple of float
        Continuous state.
    sector, a_drives : int, bool
        Discrete state.
    direction : float
        Direction of motion at the start of the interval (+1 or -1).
    load : float
        Load torque in N m.

    Returns
    -------
    float
        The guard value.
    """
    if kind == PASSAGE_UP or kind == PASSAGE_DOWN:
        if c[C_THERMO][TH_FOURIER] != 0.0:
            return -1.0                      # the Fourier model has no vane passages
        low, high = geometry.sector_bounds(c[C_GEOMETRY], sector, a_drives)
        return x[PHI] - high if kind == PASSAGE_UP else low - x[PHI]
    if kind == ZERO_SPEED:
        return -direction * x[OMEGA]
    if kind == BREAKAWAY:
        return (abs(applied_torque_k(c, x, sector, a_drives, load))
                - c[C_FRICTION][friction.FR_STICTION])
    spools = c[C_SPOOLS]
    rate = x[SPOOL_A_RATE if kind == SPOOL_A_STOP else SPOOL_B_RATE]
    if spools[SP_OMEGA] == 0.0 or spools[SP_DAMPING] == 0.0 or rate == 0.0:
        return -1.0
    # The stop the spool moves towards: x - stroke moving up, -x - stroke moving down
    # (never 0 where the direction turns, inside the stroke).
    position = x[SPOOL_A if kind == SPOOL_A_STOP else SPOOL_B]
    return (position if rate > 0.0 else -position) - spools[SP_LIMIT]


@kernel
def apply_event_k(c: Constants, kind: int, x: Vector, sector: int, a_drives: bool,
                  load: float) -> tuple[Vector, int, bool]:
    """Return (x, sector, stuck) after the transition of an event at state x."""
    if kind == PASSAGE_UP or kind == PASSAGE_DOWN:
        new_sector = sector + 1 if kind == PASSAGE_UP else sector - 1
        return volume_jump_k(c, x, sector, a_drives, new_sector, a_drives), new_sector, False
    if kind == ZERO_SPEED:
        x = (x[PHI], 0.0, x[P_A], x[P_B], x[M_A], x[M_B], x[M_SUPPLIED], x[M_EXHAUSTED],
             x[SPOOL_A], x[SPOOL_A_RATE], x[SPOOL_B], x[SPOOL_B_RATE])
        return x, sector, stuck_k(c, x, sector, a_drives, load)
    if kind == BREAKAWAY:
        return x, sector, False
    # An inelastic end stop: the spool is held at the stroke, its velocity zeroed (its
    # kinetic energy is lost, none gained). There the spring force omega^2 (X - x), with
    # the command |X| <= stroke, never pushes outward: it stays until the command moves
    # back; at rest its guard is negative, so that the stop fires once.
    limit = c[C_SPOOLS][SP_LIMIT]
    if kind == SPOOL_A_STOP:
        x = x[:SPOOL_A] + (math.copysign(limit, x[SPOOL_A]), 0.0) + x[SPOOL_B:]
    else:
        x = x[:SPOOL_B] + (math.copysign(limit, x[SPOOL_B]), 0.0)
    return x, sector, stuck_k(c, x, sector, a_drives, load)


@kernel
def apply_command_k(c: Constants, x: Vector, sector: int, a_drives: bool, stuck: bool,
                    valve_a: float, valve_b: float,
                    load: float) -> tuple[Vector, int, bool, bool]:
    """Return (x, sector, a_drives, stuck) brought in line with new inputs.

    A change of driving chamber changes the volume functions at fixed phi (the isolated
    cells change owner); it is applied as a volume jump. Stiction is re-evaluated for
    the new drive and load torque. Ideal valves (no spool dynamics) take the command at
    once: their spool states jump to it.
    """
    if c[C_SPOOLS][SP_OMEGA] == 0.0:
        x = x[:SPOOL_A] + (valve_a, 0.0, valve_b, 0.0)
    new_a_drives = driving_chamber_k(valve_a, valve_b, a_drives)
    if new_a_drives != a_drives:
        new_sector = chamber_sector_k(c, x[PHI], new_a_drives)
        x = volume_jump_k(c, x, sector, a_drives, new_sector, new_a_drives)
        sector, a_drives = new_sector, new_a_drives
    return x, sector, a_drives, stuck_k(c, x, sector, a_drives, load)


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
        if params.volume_model == 'cells':
            raise ValueError("volume_model = 'cells': this needs the cell model "
                             '(airmotor_sim.physics.cells; simulate, sweep, characteristics '
                             'and motor_node run it), not the lumped one')
        self.chambers = (self.geometry if params.volume_model == 'exact'
                         else FourierChambers(params))
        self.valve_a = Valve(params, 'a')
        self.valve_b = Valve(params, 'b')
        self.conservative = params.vane_transition == 'conservative'
        self._rt = params.gas_constant * params.supply_temperature
        series = self.chambers.has_sectors is False
        thermo = (params.heat_capacity_ratio, params.heat_capacity_ratio * self._rt,
                  1.0 / params.inertia, 1.0 if self.conservative else 0.0,
                  1.0 if series else 0.0, float(params.vanes),
                  1.0 if params.thermal_model == 'energy' else 0.0, params.gas_constant,
                  params.supply_temperature, params.heat_transfer,
                  params.wall_temperature or params.supply_temperature)
        coefficients = self.chambers.coefficients if series else _NO_SERIES
        chambers = (params.internal_leakage, params.external_leakage, params.dead_volume_a,
                    params.dead_volume_b, params.exhaust_pressure, 0.0)
        spools = (2.0 * math.pi * params.valve_bandwidth, params.valve_damping,
                  params.max_spool_displacement)
        #: The constants the kernel functions take, in the slots C_GEOMETRY ... C_SPOOLS.
        self.constants: Constants = (self.geometry.constants, self.valve_a.constants,
                                     self.valve_b.constants,
                                     friction.friction_constants(params), thermo, coefficients,
                                     chambers, spools)

    def disturbed_constants(self, supply_pressure: float, leak_a: float) -> tuple:
        """Return this model's constants with the supply pressure in force and a leak of
        chamber A.

        For faults injected at run time (motor_node's ``supply_loss`` and ``leak``), to
        integrate with instead of :attr:`constants` (``advance(..., constants)``): both
        valves' supply pressure is ``supply_pressure`` and chamber A leaks to the exhaust
        through the laminar conductance ``leak_a`` (w = leak_a (P_a - P_e), like the
        external leakage); the rest is shared. With ``params.supply_pressure`` and 0 they
        compute exactly what this model does.

        Parameters
        ----------
        supply_pressure : float
            Absolute supply pressure in Pa (> 0).
        leak_a : float
            Conductance of the leak in kg/(s Pa) (>= 0).

        Returns
        -------
        tuple
            The disturbed constants, of the same structure and types.
        """
        c = self.constants
        valve_a, valve_b, chambers = (list(c[C_VALVE_A]), list(c[C_VALVE_B]),
                                      list(c[C_CHAMBERS]))
        valve_a[flow.V_SUPPLY] = valve_b[flow.V_SUPPLY] = float(supply_pressure)
        chambers[CH_LEAK_A] = float(leak_a)
        return (c[C_GEOMETRY], tuple(valve_a), tuple(valve_b), c[C_FRICTION], c[C_THERMO],
                c[C_SERIES], tuple(chambers), c[C_SPOOLS])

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
        v_a, v_b, _ = chamber_volumes_k(self.constants, p.initial_angle, sector, a_drives)
        p_a, p_b = p.start_pressure_a, p.start_pressure_b
        x = (p.initial_angle, p.initial_velocity, p_a, p_b,
             p_a * v_a / self._rt, p_b * v_b / self._rt, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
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

    def fast_rates(self, samples: int = 512) -> dict[str, float]:
        """Return the fastest rates of the right-hand side that do not grow with the
        speed, each at its largest over the states the motor can be in, in 1/s.

        An explicit step h is stable while h * rate stays within the method's stability
        interval. The other fast rates grow with |omega|: the adiabatic compression
        k |dV_a/dt| / V of (3.16)/(3.17), and the vane passages, N |omega|. The rates of
        the gas and the valves are :func:`pressure_stiffness_k`'s parts, evaluated at
        their worst: the smallest chamber volume (dead volume included) of one vane
        pitch.

        Parameters
        ----------
        samples : int
            Angles sampled over one vane pitch.

        Returns
        -------
        dict
            ``'viscous'``: M_f / J, the speed equation's own rate (3.18), in every state.
            ``'gas_spring'``: sqrt(k (dV_a/dphi)^2 (P_a/V_a + P_b/V_b) / J), the angular
            frequency of the rotor oscillating against the two gas columns (the
            coupling of (3.16)/(3.17) with (3.18) through dV_a/dt), with both chambers at
            supply pressure at its worst angle, which it nears whenever the motor runs
            against a load. ``'valve_spools'``: :func:`spool_rate_k` (0 for ideal
            valves). ``'leakage'``: :func:`leakage_rate_k` (0 without leakage).
            ``'wall_heat'``: :func:`wall_heat_rate_k` for chambers at exhaust pressure
            (0 in the paper's model). ``'valve_flow'``: :func:`valve_flow_rate_k` on the
            laminar band next to either port with the valves fully open, which lasts
            only while a chamber settles at the port pressure.
        """
        p, c = self.params, self.constants
        pitch = 2.0 * math.pi / p.vanes
        volumes = np.array([chamber_volumes_k(c, phi, chamber_sector_k(c, phi, True), True)
                            for phi in -p.sealing_angle + pitch * np.arange(samples) / samples])
        v_a, v_b, slope = volumes.T
        smallest = float(volumes[:, :2].min())
        gas_spring = math.sqrt(float(np.max(slope**2 * (1.0 / v_a + 1.0 / v_b)))
                               * p.heat_capacity_ratio * p.supply_pressure / p.inertia)

        def state(pressure: float) -> Vector:
            """Both chambers at ``pressure`` in the smallest volume."""
            mass = pressure * smallest / self._rt
            return (0.0, 0.0, pressure, pressure, mass, mass, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

        stroke = p.max_spool_displacement
        valve_flow = max(valve_flow_rate_k(c, state(pressure), smallest, smallest, spool, spool)
                         for spool, pressure in ((stroke, p.supply_pressure * (1.0 - 1e-9)),
                                                 (-stroke, p.exhaust_pressure * (1.0 + 1e-9))))
        return {'viscous': p.viscous_friction / p.inertia, 'gas_spring': gas_spring,
                'valve_spools': spool_rate_k(c), 'leakage': leakage_rate_k(c, smallest, smallest),
                'wall_heat': wall_heat_rate_k(c, state(p.exhaust_pressure)),
                'valve_flow': valve_flow}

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
        v_a, v_b, slope, spool_a, spool_b, mdot_a, mdot_b, t_a, t_b = outputs_k(
            self.constants, x, mode.sector, mode.a_drives, command.valve_a, command.valve_b)
        return MotorOutputs(v_a=v_a, v_b=v_b, dva_dphi=slope,
                            torque=(x[P_A] - x[P_B]) * slope, mdot_a=mdot_a, mdot_b=mdot_b,
                            temperature_a=t_a, temperature_b=t_b, spool_a=spool_a,
                            spool_b=spool_b)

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

    def spool_position(self, state: MotorState, valve: str) -> float:
        """Return the spool displacement of valve ``valve`` ('a' or 'b') in m."""
        return state.x[_SPOOL_SLOTS[valve][0]]

    def hold_spool(self, state: MotorState, valve: str) -> MotorState:
        """Return ``state`` with the spool of valve ``valve`` ('a' or 'b') stopped.

        For a spool stuck where it is (motor_node's ``valve_a_stuck`` and
        ``valve_b_stuck``): its velocity is 0, everything else is kept.
        """
        rate = _SPOOL_SLOTS[valve][1]
        x = state.x
        return MotorState(state.t, x[:rate] + (0.0,) + x[rate + 1:], state.mode)

    def rebase(self, state: MotorState, command: ValveCommand) -> MotorState:
        """Carry a state of another model (other parameters) over to this one.

        phi, omega, pressures, chamber masses, air counters and spools carry over; the
        sector and the stiction mode are recomputed because geometry and friction may
        differ.

        Parameters
        ----------
        state : MotorState
            The state under the previous parameters.
        command : ValveCommand
            The inputs in force (the load torque decides stiction).

        Returns
        -------
        MotorState
            The same continuous state with this model's mode.
        """
        a_drives = state.mode.a_drives
        sector = self.geometry.sector_of(state.x[PHI], a_drives)
        mode = self.settle_mode(state.x, Mode(sector, a_drives, stuck=False), command)
        return MotorState(state.t, state.x, mode)


def apply_command(model: AirMotorModel, state: MotorState,
                  command: ValveCommand) -> MotorState:
    """Bring a state's discrete part in line with new inputs (see apply_command_k).

    Parameters
    ----------
    model : AirMotorModel
        The model.
    state : MotorState
        State before the new inputs take effect.
    command : ValveCommand
        The new inputs.

    Returns
    -------
    MotorState
        The state the integration continues from.
    """
    mode = state.mode
    x, sector, a_drives, stuck = apply_command_k(
        model.constants, state.x, mode.sector, mode.a_drives, mode.stuck, command.valve_a,
        command.valve_b, command.load_torque)
    if (sector, a_drives, stuck) == (mode.sector, mode.a_drives, mode.stuck):
        return MotorState(state.t, x, mode)
    return MotorState(state.t, x, Mode(sector, a_drives, stuck))


def event_functions(model: AirMotorModel, x0: Vector, mode: Mode,
                    command: ValveCommand) -> dict[int, Callable[[Vector], float]]:
    """Return the guard functions armed in ``mode``, by event kind (for solve_ivp).

    Parameters
    ----------
    model : AirMotorModel
        The model.
    x0 : tuple of float
        State at the start of the interval (sets the direction of motion).
    mode : Mode
        Discrete state over the interval.
    command : ValveCommand
        Inputs over the interval.

    Returns
    -------
    dict
        ``{kind: g(x)}``; each g is negative before its event and crosses zero upwards.
    """
    c, load = model.constants, command.load_torque
    direction = motion_direction_k(c, x0, mode.sector, mode.a_drives, load)
    if mode.stuck:
        kinds = STUCK_EVENTS
    elif model.chambers.has_sectors:
        kinds = SLIDING_EVENTS
    else:
        kinds = (ZERO_SPEED,)                # the Fourier model has no vane passages
    if model.params.valve_bandwidth > 0.0 and model.params.valve_damping > 0.0:
        kinds += SPOOL_EVENTS
    return {kind: (lambda x, kind=kind: guard(c, kind, x, mode.sector, mode.a_drives,
                                              direction, load))
            for kind in kinds}


def apply_event(model: AirMotorModel, kind: int, x: Vector, mode: Mode,
                command: ValveCommand) -> tuple[Vector, Mode]:
    """Apply the transition of one event at the state where it occurs.

    Parameters
    ----------
    model : AirMotorModel
        The model.
    kind : int
        PASSAGE_UP, PASSAGE_DOWN, ZERO_SPEED, BREAKAWAY, SPOOL_A_STOP or SPOOL_B_STOP.
    x : tuple of float
        Continuous state at the event.
    mode : Mode
        Discrete state before the event.
    command : ValveCommand
        Current inputs.

    Returns
    -------
    tuple
        The continuous state and the discrete state after the event.
    """
    x, sector, stuck = apply_event_k(model.constants, kind, x, mode.sector, mode.a_drives,
                                     command.load_torque)
    return x, Mode(sector, mode.a_drives, stuck)
