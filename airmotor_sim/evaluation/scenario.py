"""What a closed-loop run is given: a scenario of input changes, and the targets a tuned
controller meets on the standard scenario.

A scenario is data (events in time order), so that the offline loops
(:mod:`airmotor_sim.evaluation.runners`) and the loop over DDS
(:mod:`airmotor_sim.harness.dds_loop`) play the same one.
"""

from __future__ import annotations

from dataclasses import dataclass

@dataclass(frozen=True)
class Event:
    """A change of the inputs at time ``time`` (s): a new setpoint and/or load torque.

    Attributes
    ----------
    time : float
        When the change happens, s from the start.
    setpoint : float or None
        New speed setpoint in rad/s; None keeps the current one.
    load_torque : float or None
        New external load torque in N m (positive in +phi); None keeps the current one.
    supply_pressure : float or None
        New absolute supply pressure in Pa (a parameter change, as ``ros2 param set``);
        None keeps the current one. Only :func:`run_driver_loop`.
    fault : tuple of (str, bool), or None
        A fault of :mod:`airmotor_sim.driver.faults` to inject (True) or clear (False).
        Only :func:`run_driver_loop`.
    """

    time: float
    setpoint: float | None = None
    load_torque: float | None = None
    supply_pressure: float | None = None
    fault: tuple[str, bool] | None = None


@dataclass(frozen=True)
class Scenario:
    """A sequence of input changes over a run of ``duration`` seconds, from rest.

    Attributes
    ----------
    duration : float
        Length of the run in s.
    events : tuple of Event
        Changes in time order; before the first, setpoint and load are 0.
    """

    duration: float
    events: tuple[Event, ...]

    def __post_init__(self) -> None:
        times = [event.time for event in self.events]
        if times != sorted(times) or any(not 0.0 <= t <= self.duration for t in times):
            raise ValueError('scenario events must be in time order within [0, duration]')


#: Targets of issue 5 for the tuned controller, in the units of the figures.
TARGETS = {
    'settling_time': 0.3,      # s, to +-2 %
    'overshoot': 10.0,         # % of the step
    'steady_state_error': 0.5,  # |%| of the setpoint
    'recovery_time': 0.5,      # s, to +-2 % after a 1 N m load step
    'rest_speed': 0.5,         # rad/s, largest |omega| at setpoint 0
    'rest_breakaways': 0,      # stick-slip cycles at rest (no limit cycle)
}

#: The scenario of the targets, from rest: 0 -> 40 rad/s, a load step, stop and rest,
#: 0 -> -30 rad/s, a load step. LOAD_STEP is the size of the load steps (against the
#: motion), N m.
FORWARD_SPEED = 40.0
BACKWARD_SPEED = -30.0
LOAD_STEP = 1.0
STANDARD_SCENARIO = Scenario(duration=6.5, events=(
    Event(0.0, setpoint=FORWARD_SPEED),
    Event(1.0, load_torque=-LOAD_STEP),             # against forward motion
    Event(1.6, setpoint=0.0, load_torque=0.0),
    Event(5.1, setpoint=BACKWARD_SPEED),            # hunting would show within 3.5 s
    Event(5.9, load_torque=LOAD_STEP),              # against backward motion
))

