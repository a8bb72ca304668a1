"""Faults injected into the simulated motor at run time, without ROS: what each does.

Each fault is on while injected and off after it is cleared (or after a reset); while
none is injected the motor is exactly the one without faults. :data:`FAULT_TABLE` is
the one place that says what every fault does and which stage of the driver's pipeline
applies it (:mod:`airmotor_sim.driver.runtime`); the stage holds the fault's state:

- ``valve_a_stuck``, ``valve_b_stuck`` (command stage,
  :class:`~airmotor_sim.driver.command.CommandStage`): the spool stops where it is at
  injection (its velocity is set to 0: :meth:`AirMotorModel.hold_spool
  <airmotor_sim.physics.model.AirMotorModel.hold_spool>`) and holds that opening
  whatever is commanded, the watchdog's closing included; with ideal valves that is the
  opening last commanded.
- ``supply_loss`` (plant stage, :class:`~airmotor_sim.driver.plant.Plant`): the supply
  pressure falls from ``supply_pressure`` to the exhaust pressure,
  P_s(t) = P_e + (P_s - P_e) exp(-(t - t_0) / ``fault_time_constant``), held over each
  physics tick; at clearing it is back at once (the plant changes only while the fault
  is injected).
- ``leak`` (plant stage): chamber A leaks to the exhaust through the laminar conductance
  ``fault_leak_conductance``, w = c (P_a - P_e) (the external leakage's law).
- ``feedback_loss`` (measurement stage,
  :class:`~airmotor_sim.driver.measurement.Measurement`): nothing is published on the
  measurement topics (the ground truth goes on): the controller's feedback watchdog
  must react.
- ``sensor_freeze`` (measurement stage): the publications go on, with new stamps, but
  with the values of the last measurement before the injection.

:class:`Faults` keeps which faults are injected, in the order they are reported.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass


class Stage(enum.Enum):
    """The stage of the driver's pipeline a fault acts in."""

    COMMAND = 'command'
    PLANT = 'plant'
    MEASUREMENT = 'measurement'


@dataclass(frozen=True)
class FaultSpec:
    """What one fault does.

    Attributes
    ----------
    stage : Stage
        The stage that applies it.
    description : str
        One line for the log and the service answers.
    """

    stage: Stage
    description: str


VALVE_A_STUCK = 'valve_a_stuck'
VALVE_B_STUCK = 'valve_b_stuck'
SUPPLY_LOSS = 'supply_loss'
FEEDBACK_LOSS = 'feedback_loss'
SENSOR_FREEZE = 'sensor_freeze'
LEAK = 'leak'
#: Every fault by name, in the order they are reported, with what it does (module
#: docstring).
FAULT_TABLE: dict[str, FaultSpec] = {
    VALVE_A_STUCK: FaultSpec(Stage.COMMAND, 'the spool of valve A holds its opening'),
    VALVE_B_STUCK: FaultSpec(Stage.COMMAND, 'the spool of valve B holds its opening'),
    SUPPLY_LOSS: FaultSpec(Stage.PLANT, 'the supply pressure falls to the exhaust pressure'),
    FEEDBACK_LOSS: FaultSpec(Stage.MEASUREMENT, 'no joint_states or pressures are published'),
    SENSOR_FREEZE: FaultSpec(Stage.MEASUREMENT,
                         'the measurements are published with frozen values'),
    LEAK: FaultSpec(Stage.PLANT, 'chamber A leaks to the exhaust'),
}
#: Every fault's name, in the order they are reported.
FAULT_NAMES = tuple(FAULT_TABLE)


class UnknownFaultError(ValueError):
    """A fault name that is not one of :data:`FAULT_NAMES` (one line naming the known ones)."""

    def __init__(self, name: object) -> None:
        super().__init__(f'unknown fault {name!r}: the faults are {", ".join(FAULT_NAMES)}')


class Faults:
    """The injected faults."""

    def __init__(self) -> None:
        self._injected: set[str] = set()

    def set(self, name: str, injected: bool) -> bool:
        """Inject or clear ``name``; return True if that changed it.

        Raises
        ------
        UnknownFaultError
            If ``name`` is not a fault.
        """
        if name not in FAULT_TABLE:
            raise UnknownFaultError(name)
        if injected == (name in self._injected):
            return False
        if injected:
            self._injected.add(name)
        else:
            self._injected.discard(name)
        return True

    @property
    def active(self) -> tuple[str, ...]:
        """The injected faults, in the order of :data:`FAULT_NAMES`."""
        return tuple(name for name in FAULT_NAMES if name in self._injected)

    def __contains__(self, name: str) -> bool:
        return name in self._injected

    def __bool__(self) -> bool:
        return bool(self._injected)
