"""Valve orifice flow, paper equations (3.12)-(3.14), or ISO 6358.

With ``flow_model = 'paper'`` the mass flow through an opening of area A X is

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

With ``flow_model = 'iso6358'`` the valve is described as valve catalogues do, by its
sonic conductance C (m^3/(s Pa)) and critical pressure ratio b (ISO 6358-1:2013,
formula of the mass flow rate):

    w = C P_u rho_0 sqrt(T_0 / T_u)                              p_r <= b  (choked)
    w = C P_u rho_0 sqrt(T_0 / T_u) sqrt(1 - ((p_r - b)/(1 - b))^2)   b < p_r <= 1

with the ISO 8778 reference atmosphere rho_0 = 1.185 kg/m^3, T_0 = 293.15 K; C scales
with the opening (C at full opening, ``sonic_conductance_a``/``_b``); b is
``critical_pressure_ratio``. The same laminar band as above (a straight line to zero
above ``laminar_pressure_ratio``, continuous there) removes the infinite slope at
p_r = 1 (ISO 6358-3 prescribes a linear laminar region for the same reason).

Both models have a spool overlap ``valve_dead_band`` d: no flow while |X| <= d, and an
opening min(|X|, X_max) - d beyond it (d = 0: the paper's A |X|).
"""

from __future__ import annotations

import math

from airmotor_sim.physics.jit import kernel
from airmotor_sim.physics.params import MotorParams

#: ISO 8778 standard reference atmosphere (ANR): density in kg/m^3, temperature in K.
ISO_REFERENCE_DENSITY = 1.185
ISO_REFERENCE_TEMPERATURE = 293.15

#: Layout of the flow constants: those of f ((3.14) or ISO 6358, F_ISO != 0 for the
#: latter), then those of one valve.
(F_CRITICAL, F_SUBSONIC, F_EXP_LOW, F_EXP_HIGH, F_LINEAR_RATIO, F_LINEAR_SLOPE, F_ISO,
 V_CONDUCTANCE, V_MAX_SPOOL, V_SUPPLY, V_EXHAUST, V_DEAD_BAND) = range(12)

Constants = tuple[float, ...]


@kernel
def _subsonic(c: Constants, ratio: float) -> float:
    # The subsonic branch peaks at (2/(k+1))^(k/(k-1)) = 0.5283 for air, just above the
    # rounded C_r = 0.528; capping at 1 keeps f monotonic.
    return min(1.0, c[F_SUBSONIC] * math.sqrt(
        max(ratio ** c[F_EXP_LOW] - ratio ** c[F_EXP_HIGH], 0.0)))


@kernel
def _iso_subsonic(c: Constants, ratio: float) -> float:
    """ISO 6358's subsonic factor sqrt(1 - ((p_r - b)/(1 - b))^2)."""
    u = (ratio - c[F_CRITICAL]) / (1.0 - c[F_CRITICAL])
    return math.sqrt(max(1.0 - u * u, 0.0))


@kernel
def flow_function(c: Constants, ratio: float) -> float:
    """Return f(p_r) of (3.14) or ISO 6358, regularised on the laminar band."""
    if ratio <= c[F_CRITICAL]:
        return 1.0                                   # (3.14) or ISO 6358, choked
    if ratio > c[F_LINEAR_RATIO]:
        return c[F_LINEAR_SLOPE] * (1.0 - ratio)     # laminar band, see above
    if c[F_ISO] != 0.0:
        return _iso_subsonic(c, ratio)               # ISO 6358, subsonic
    return _subsonic(c, ratio)                       # (3.14), subsonic


@kernel
def _port(c: Constants, spool: float) -> tuple[float, float]:
    """Return the pressure of the port the spool connects to and the valve's conductance.

    X > 0 connects the supply, X < 0 the exhaust; |X| is clamped to the spool limit and
    the dead band is taken off it. A closed valve (|X| <= dead band) has zero
    conductance. The conductance is w / (P_u f(p_r)) in kg/(s Pa): C_d C_0 A |X| /
    sqrt(T_s) of (3.13), or C(X) rho_0 sqrt(T_0 / T_s) of ISO 6358.
    """
    if spool > 0.0:
        opening = min(spool, c[V_MAX_SPOOL]) - c[V_DEAD_BAND]
        if opening > 0.0:
            return c[V_SUPPLY], c[V_CONDUCTANCE] * opening
    elif spool < 0.0:
        opening = min(-spool, c[V_MAX_SPOOL]) - c[V_DEAD_BAND]
        if opening > 0.0:
            return c[V_EXHAUST], c[V_CONDUCTANCE] * opening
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
    if c[F_ISO] != 0.0:
        u = (ratio - c[F_CRITICAL]) / (1.0 - c[F_CRITICAL])
        root = math.sqrt(max(1.0 - u * u, 0.0))
        return -u / ((1.0 - c[F_CRITICAL]) * root) if root > 0.0 else 0.0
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
    """The orifice flow function f(p_r) of (3.14) or of ISO 6358, regularised near 1.

    Parameters
    ----------
    heat_capacity_ratio : float
        k, the ratio of specific heats ((3.14) only).
    critical_pressure_ratio : float
        C_r of (3.14), or b of ISO 6358; below it the flow is choked.
    laminar_pressure_ratio : float
        Above it f is a straight line to zero at p_r = 1.
    iso6358 : bool
        True for ISO 6358's subsonic branch instead of (3.14)'s.
    """

    def __init__(self, heat_capacity_ratio: float, critical_pressure_ratio: float,
                 laminar_pressure_ratio: float = 0.999, iso6358: bool = False) -> None:
        k, cr = heat_capacity_ratio, critical_pressure_ratio
        exp_low, exp_high = 2.0 / k, (k + 1.0) / k
        self.subsonic_coefficient = 1.0 / math.sqrt(cr**exp_low - cr**exp_high)
        linear_ratio = max(laminar_pressure_ratio, cr)
        partial = (cr, self.subsonic_coefficient, exp_low, exp_high, linear_ratio, 0.0,
                   1.0 if iso6358 else 0.0)
        edge = _iso_subsonic(partial, linear_ratio) if iso6358 else _subsonic(partial,
                                                                             linear_ratio)
        #: The constants tuple the kernel functions take.
        self.constants: Constants = partial[:F_LINEAR_SLOPE] + (
            edge / (1.0 - linear_ratio), partial[F_ISO])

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
    exhaust, X = 0 closes it. The opening is min(|X|, ``max_spool_displacement``) less
    the dead band; its flow is (3.13) or ISO 6358 (``flow_model``).

    Parameters
    ----------
    params : MotorParams
        Supply and exhaust conditions, flow model and constants, the spool limit and the
        dead band.
    side : str
        'a' or 'b': the valve's own port width (paper) or sonic conductance (ISO 6358).
    """

    def __init__(self, params: MotorParams, side: str) -> None:
        iso = params.flow_model == 'iso6358'
        self.flow_function = FlowFunction(params.heat_capacity_ratio,
                                          params.critical_pressure_ratio,
                                          params.laminar_pressure_ratio, iso)
        self.port_width = getattr(params, f'port_width_{side}')
        self.max_spool = params.max_spool_displacement
        self.dead_band = params.valve_dead_band
        if iso:
            # C rho_0 sqrt(T_0 / T_s) per m of opening: C is given at full opening.
            conductance = (getattr(params, f'sonic_conductance_{side}')
                           / (params.max_spool_displacement - params.valve_dead_band)
                           * ISO_REFERENCE_DENSITY
                           * math.sqrt(ISO_REFERENCE_TEMPERATURE / params.supply_temperature))
        else:
            # C_d C_0 / sqrt(T_s) of (3.13) times the port width A, in kg/(s Pa m).
            conductance = (params.discharge_coefficient * params.flow_constant
                           / math.sqrt(params.supply_temperature)) * self.port_width
        #: The constants tuple the kernel functions take.
        self.constants: Constants = self.flow_function.constants + (
            conductance, params.max_spool_displacement, params.supply_pressure,
            params.exhaust_pressure, params.valve_dead_band)

    def opening(self, spool: float) -> float:
        """Return the effective opening min(|X|, X_max) - dead band (>= 0) in m."""
        return max(min(abs(spool), self.max_spool) - self.dead_band, 0.0)

    def opening_area(self, spool: float) -> float:
        """Return the opening area A (min(|X|, X_max) - dead band) in m^2 ((3.13))."""
        return self.port_width * self.opening(spool)

    def mass_flow(self, spool: float, chamber_pressure: float) -> float:
        """Return the mass flow into the chamber, (3.13) or ISO 6358 in both directions.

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
