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

from airmotor_sim.params import MotorParams

#: Pressure ratio above which f is linearised to reach zero at p_r = 1.
LAMINAR_PRESSURE_RATIO = 0.999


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
        self.k = heat_capacity_ratio
        self.critical_ratio = critical_pressure_ratio
        self._exp_low = 2.0 / heat_capacity_ratio
        self._exp_high = (heat_capacity_ratio + 1.0) / heat_capacity_ratio
        cr = critical_pressure_ratio
        self.subsonic_coefficient = 1.0 / math.sqrt(cr**self._exp_low - cr**self._exp_high)
        self._linear_ratio = max(LAMINAR_PRESSURE_RATIO, cr)
        self._linear_slope = self._subsonic(self._linear_ratio) / (1.0 - self._linear_ratio)
        #: The largest |df/dp_r|, reached on the laminar band; bounds the ODE stiffness.
        self.max_slope = self._linear_slope

    def _subsonic(self, ratio: float) -> float:
        # The subsonic branch peaks at (2/(k+1))^(k/(k-1)) = 0.5283 for air, just above
        # the rounded C_r = 0.528; capping at 1 keeps f monotonic.
        return min(1.0, self.subsonic_coefficient * math.sqrt(
            max(ratio**self._exp_low - ratio**self._exp_high, 0.0)))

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
        if ratio <= self.critical_ratio:
            return 1.0
        if ratio > self._linear_ratio:
            return self._linear_slope * (1.0 - ratio)
        return self._subsonic(ratio)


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
        self.supply_pressure = params.supply_pressure
        self.exhaust_pressure = params.exhaust_pressure
        #: C_d C_0 / sqrt(T_s) of (3.13), in kg/(s Pa m^2).
        self.coefficient = (params.discharge_coefficient * params.flow_constant
                            / math.sqrt(params.supply_temperature))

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
        if spool > 0.0:
            port_pressure = self.supply_pressure
        elif spool < 0.0:
            port_pressure = self.exhaust_pressure
        else:
            return 0.0
        conductance = self.coefficient * self.port_width * min(abs(spool), self.max_spool)
        if port_pressure >= chamber_pressure:
            return conductance * port_pressure * self.flow_function(
                chamber_pressure / port_pressure)
        return -conductance * chamber_pressure * self.flow_function(
            port_pressure / chamber_pressure)

    def max_flow_slope(self, spool: float) -> float:
        """Return a bound on |d(mass_flow)/d(chamber_pressure)| in kg/(s Pa).

        Parameters
        ----------
        spool : float
            Signed spool displacement X in m.

        Returns
        -------
        float
            The bound, reached on the laminar band of f; 0 when the valve is closed.
        """
        return self.coefficient * self.opening_area(spool) * (
            self.flow_function.max_slope + 1.0)
