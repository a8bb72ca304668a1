"""Valve orifice flow, paper equations (3.12)-(3.14).

The mass flow through an opening of area A X is

    w = C_d C_0 (A X) P_u f(p_r) / sqrt(T_s),        p_r = P_d / P_u,        (3.13)

with f = 1 when choked (p_r <= C_r) and f = C_k sqrt(p_r^(2/k) - p_r^((k+1)/k)) above
(3.14). Differences from the printed text, each for a physical reason:

- C_k is computed as 1 / sqrt(C_r^(2/k) - C_r^((k+1)/k)) so that f is continuous at
  C_r for any k and C_r (3.864 in the paper; 3.8625 for k = 1.4, C_r = 0.528).
- f has an infinite slope at p_r = 1, which makes the ODE stiff as a chamber approaches
  the port pressure. It is replaced by a straight line to zero on (0.999, 1], the
  laminar band ISO 6358 and Simscape use; elsewhere f is unchanged.
- Flow is bidirectional, from the higher to the lower pressure, and the upstream
  temperature is the supply temperature T_s in both directions (the text's T_a, T_b
  are not states of the model).
"""

from __future__ import annotations

import math

from airmotor_sim.physics.jit import kernel
from airmotor_sim.physics.params import MotorParams

#: Pressure ratio above which f is linearised to reach zero at p_r = 1.
LAMINAR_PRESSURE_RATIO = 0.999

#: Layout of the flow constants: those of f (3.14), then those of one valve.
(F_CRITICAL, F_SUBSONIC, F_EXP_LOW, F_EXP_HIGH, F_LINEAR_RATIO, F_LINEAR_SLOPE,
 V_CONDUCTANCE, V_MAX_SPOOL, V_SUPPLY, V_EXHAUST) = range(10)

Constants = tuple[float, ...]


@kernel
def _subsonic(c: Constants, ratio: float) -> float:
    # The subsonic branch peaks at (2/(k+1))^(k/(k-1)) = 0.5283 for air, just above the
    # rounded C_r = 0.528; capping at 1 keeps f monotonic.
    return min(1.0, c[F_SUBSONIC] * math.sqrt(
        max(ratio ** c[F_EXP_LOW] - ratio ** c[F_EXP_HIGH], 0.0)))


@kernel
def flow_function(c: Constants, ratio: float) -> float:
    """Return f(p_r) of (3.14), regularised on the laminar band; c from FlowFunction."""
    if ratio <= c[F_CRITICAL]:
        return 1.0                                   # (3.14), choked
    if ratio > c[F_LINEAR_RATIO]:
        return c[F_LINEAR_SLOPE] * (1.0 - ratio)     # laminar band, see above
    return _subsonic(c, ratio)                       # (3.14), subsonic


@kernel
def _port(c: Constants, spool: float) -> tuple[float, float]:
    """Return the pressure of the port the spool connects to and C_d C_0 A |X| / sqrt(T_s).

    X > 0 connects the supply, X < 0 the exhaust; |X| is clamped to the spool limit. A
    closed valve (X = 0) has zero conductance.
    """
    if spool > 0.0:
        return c[V_SUPPLY], c[V_CONDUCTANCE] * min(spool, c[V_MAX_SPOOL])
    if spool < 0.0:
        return c[V_EXHAUST], c[V_CONDUCTANCE] * min(-spool, c[V_MAX_SPOOL])
    return c[V_EXHAUST], 0.0


@kernel
def mass_flow(c: Constants, spool: float, chamber_pressure: float) -> float:
    """Return the mass flow in kg/s into a chamber through a valve, (3.13) both ways."""
    port_pressure, conductance = _port(c, spool)     # w = q(X, P), (3.12)
    if conductance == 0.0:
        return 0.0
    if port_pressure >= chamber_pressure:            # (3.13), into the chamber
        return conductance * port_pressure * flow_function(c, chamber_pressure / port_pressure)
    # (3.13) reversed: out of the chamber, which is then upstream.
    return -conductance * chamber_pressure * flow_function(c, port_pressure / chamber_pressure)


@kernel
def _flow_function_slope(c: Constants, ratio: float) -> float:
    """Return df/dp_r (<= 0)."""
    if ratio <= c[F_CRITICAL]:
        return 0.0
    if ratio > c[F_LINEAR_RATIO]:
        return -c[F_LINEAR_SLOPE]
    inner = ratio ** c[F_EXP_LOW] - ratio ** c[F_EXP_HIGH]
    if inner <= 0.0 or c[F_SUBSONIC] * math.sqrt(inner) >= 1.0:
        return 0.0
    d_inner = (c[F_EXP_LOW] * ratio ** (c[F_EXP_LOW] - 1.0)
               - c[F_EXP_HIGH] * ratio ** (c[F_EXP_HIGH] - 1.0))
    return c[F_SUBSONIC] * d_inner / (2.0 * math.sqrt(inner))


@kernel
def flow_slope(c: Constants, spool: float, chamber_pressure: float) -> float:
    """Return |d(mass_flow)/d(chamber_pressure)| in kg/(s Pa) at this pressure.

    Explicit integrators use it to keep the step within their stability region: the
    pressure equation's eigenvalue is about k R T_s |dw/dP| / V.
    """
    port_pressure, conductance = _port(c, spool)
    if conductance == 0.0:
        return 0.0
    if port_pressure >= chamber_pressure:
        return conductance * abs(_flow_function_slope(c, chamber_pressure / port_pressure))
    ratio = port_pressure / chamber_pressure
    return conductance * abs(flow_function(c, ratio) - ratio * _flow_function_slope(c, ratio))


class FlowFunction:
    """The orifice flow function f(p_r) of (3.14), regularised near p_r = 1.

    Parameters
    ----------
    heat_capacity_ratio : float
        k, the ratio of specific heats.
    critical_pressure_ratio : float
        C_r; below it the flow is choked.
    """

    def __init__(self, heat_capacity_ratio: float, critical_pressure_ratio: float) -> None:
        k, cr = heat_capacity_ratio, critical_pressure_ratio
        exp_low, exp_high = 2.0 / k, (k + 1.0) / k
        self.subsonic_coefficient = 1.0 / math.sqrt(cr**exp_low - cr**exp_high)
        linear_ratio = max(LAMINAR_PRESSURE_RATIO, cr)
        partial = (cr, self.subsonic_coefficient, exp_low, exp_high, linear_ratio, 0.0)
        slope = _subsonic(partial, linear_ratio) / (1.0 - linear_ratio)
        #: The constants tuple the kernel functions take.
        self.constants: Constants = partial[:F_LINEAR_SLOPE] + (slope,)

    def __call__(self, ratio: float) -> float:
        """Return f(p_r).

        Parameters
        ----------
        ratio : float
            p_r = P_d / P_u in [0, 1].

        Returns
        -------
        float
            f in [0, 1]: 1 when choked, 0 at p_r = 1.
        """
        return flow_function(self.constants, ratio)


class Valve:
    """A 3-port valve between one chamber, the supply and the exhaust.

    The spool displacement X is signed: X > 0 connects the chamber to supply, X < 0 to
    exhaust, X = 0 closes it. The opening area is port width times |X|, with |X|
    clamped to ``max_spool_displacement``.

    Parameters
    ----------
    params : MotorParams
        Supply and exhaust conditions, flow constants and the spool limit.
    port_width : float
        Effective port width A of this valve in m.
    """

    def __init__(self, params: MotorParams, port_width: float) -> None:
        self.flow_function = FlowFunction(params.heat_capacity_ratio,
                                          params.critical_pressure_ratio)
        self.port_width = port_width
        self.max_spool = params.max_spool_displacement
        # C_d C_0 / sqrt(T_s) of (3.13) times the port width A, in kg/(s Pa m).
        conductance = (params.discharge_coefficient * params.flow_constant
                       / math.sqrt(params.supply_temperature)) * port_width
        #: The constants tuple the kernel functions take.
        self.constants: Constants = self.flow_function.constants + (
            conductance, params.max_spool_displacement, params.supply_pressure,
            params.exhaust_pressure)

    def opening_area(self, spool: float) -> float:
        """Return the opening area A |X| in m^2 for a spool displacement in m."""
        return self.port_width * min(abs(spool), self.max_spool)

    def mass_flow(self, spool: float, chamber_pressure: float) -> float:
        """Return the mass flow into the chamber, (3.13) in both directions.

        Parameters
        ----------
        spool : float
            Signed spool displacement X in m.
        chamber_pressure : float
            Absolute chamber pressure in Pa.

        Returns
        -------
        float
            Mass flow in kg/s, positive into the chamber.
        """
        return mass_flow(self.constants, spool, chamber_pressure)
