"""Faults injected into the simulated motor at run time, without ROS.

Each fault is on while injected and off after it is cleared (or after a reset); while
none is injected the motor is exactly the one without faults. What each does:

- ``valve_a_stuck``, ``valve_b_stuck``: the spool stops where it is at injection (its
  velocity is set to 0) and holds that opening whatever is commanded, the watchdog's
  closing included; with ideal valves that is the opening last commanded.
- ``supply_loss``: the supply pressure falls from ``supply_pressure`` to the exhaust
  pressure, P_s(t) = P_e + (P_s - P_e) exp(-(t - t_0) / ``fault_time_constant``), held
  over each physics tick; at clearing it is back at once (the plant changes only while
  the fault is injected).
- ``leak``: chamber A leaks to the exhaust through the laminar conductance
  ``fault_leak_conductance``, w = c (P_a - P_e) (the external leakage's law).
- ``feedback_loss``: nothing is published on the measurement topics (the ground truth
  goes on): the controller's feedback watchdog must react.
- ``sensor_freeze``: the publications go on, with new stamps, but with the values of
  the last measurement before the injection.

:class:`Faults` keeps which faults are injected and since when; the runtime
(:class:`~airmotor_sim.driver.runtime.MotorRuntime`) applies them.
"""

from __future__ import annotations

import math

VALVE_A_STUCK = 'valve_a_stuck'
VALVE_B_STUCK = 'valve_b_stuck'
SUPPLY_LOSS = 'supply_loss'
FEEDBACK_LOSS = 'feedback_loss'
SENSOR_FREEZE = 'sensor_freeze'
LEAK = 'leak'
#: Every fault by name, in the order they are reported.
FAULTS = (VALVE_A_STUCK, VALVE_B_STUCK, SUPPLY_LOSS, FEEDBACK_LOSS, SENSOR_FREEZE, LEAK)
#: What each fault does, for the log and the service answers.
DESCRIPTIONS = {
    VALVE_A_STUCK: 'the spool of valve A holds its opening',
    VALVE_B_STUCK: 'the spool of valve B holds its opening',
    SUPPLY_LOSS: 'the supply pressure falls to the exhaust pressure',
    FEEDBACK_LOSS: 'no joint_states or pressures are published',
    SENSOR_FREEZE: 'the measurements are published with frozen values',
    LEAK: 'chamber A leaks to the exhaust',
}


class UnknownFaultError(ValueError):
    """A fault name that is not one of :data:`FAULTS` (one line naming the known ones)."""

    def __init__(self, name: object) -> None:
        super().__init__(f'unknown fault {name!r}: the faults are {", ".join(FAULTS)}')


class Faults:
    """The injected faults and the model time at which each was injected."""

    def __init__(self) -> None:
        self._since: dict[str, float] = {}

    def set(self, name: str, injected: bool, t: float) -> bool:
        """Inject or clear ``name`` at model time ``t``; return True if that changed it.

        Raises
        ------
        UnknownFaultError
            If ``name`` is not a fault.
        """
        if name not in DESCRIPTIONS:
            raise UnknownFaultError(name)
        if injected == (name in self._since):
            return False
        if injected:
            self._since[name] = t
        else:
            del self._since[name]
        return True

    def clear(self) -> tuple[str, ...]:
        """Clear every fault; return the ones that were injected."""
        active = self.active
        self._since.clear()
        return active

    @property
    def active(self) -> tuple[str, ...]:
        """The injected faults, in the order of :data:`FAULTS`."""
        return tuple(name for name in FAULTS if name in self._since)

    def __contains__(self, name: str) -> bool:
        return name in self._since

    def __bool__(self) -> bool:
        return bool(self._since)

    def supply_pressure(self, t: float, supply: float, exhaust: float,
                        time_constant: float) -> float:
        """Return the supply pressure in force at model time ``t`` (Pa).

        Parameters
        ----------
        t : float
            Model time in s.
        supply, exhaust : float
            The nominal supply and the exhaust pressure in Pa.
        time_constant : float
            ``fault_time_constant`` in s.
        """
        if SUPPLY_LOSS not in self._since:
            return supply
        elapsed = max(0.0, t - self._since[SUPPLY_LOSS])
        return exhaust + (supply - exhaust) * math.exp(-elapsed / time_constant)
