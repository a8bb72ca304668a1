"""The simulated motor as a real-time driver, without ROS: a pipeline of stages.

:class:`MotorRuntime` is everything ``motor_node`` does except talking to ROS. The node
only converts messages, parameters and clock readings into calls on it, so all of this
is tested without DDS. It composes four stages, each with its own settings (a sub-table
of :class:`~airmotor_sim.driver.node_config.NodeConfig`):

- the command stage (:mod:`airmotor_sim.driver.command`): inputs in, with their arrival
  times; clamping, the watchdog, the command dead time, stuck valves and the lockstep
  account; out comes the valve command the plant sees;
- the plant (:mod:`airmotor_sim.driver.plant`): model, integrator and state, the faults
  that change the motor, recovery from a non-finite state, air consumption;
- the measurement (:mod:`airmotor_sim.driver.measurement`): the sensor models and the
  faults on the output, the ground truth;
- the loop clock (:mod:`airmotor_sim.driver.loop_clock`): when ticks are due, what each
  integrates (batched, per period or simulated), late and dropped time, clock jumps,
  the publish grid.

A tick runs them in that order: pending parameters first (between ticks, never within
one), the commands due, the plant over the interval the clock allows (split where the
watchdog's deadline falls), then the measurement if a publication is due. Every
fault is applied by the stage it affects (the table of :mod:`airmotor_sim.driver.faults`
says which); each stage's events go to one :class:`~airmotor_sim.driver.events.EventLog`
that the node drains.
"""

from __future__ import annotations

import random
import time
from dataclasses import replace
from typing import Callable, Mapping

from airmotor_sim.driver.command import CommandSettings, CommandStage, Input
from airmotor_sim.driver.diagnostics import (
    Diagnostics,
    LoopStats,
    ReportInputs,
    ReportMark,
    report,
)
from airmotor_sim.driver.events import EventLog, LogEvent
from airmotor_sim.driver.faults import (
    FAULT_TABLE,
    VALVE_A_STUCK,
    VALVE_B_STUCK,
    Faults,
    Stage,
)
from airmotor_sim.driver.loop_clock import ClockSettings, LoopClock
from airmotor_sim.driver.measurement import Measurement
from airmotor_sim.driver.motor_parameters import MotorNodeParameters
from airmotor_sim.driver.node_config import NodeConfig
from airmotor_sim.driver.plant import Plant, PlantSettings
from airmotor_sim.driver.sensors import Sample, SensorSettings
from airmotor_sim.physics.model import MotorState, ValveCommand
from airmotor_sim.physics.params import MotorParams

_NS = 1_000_000_000
#: The input and the valve ('a', 'b' of the model) of each stuck-valve fault.
_STUCK = {VALVE_A_STUCK: (Input.VALVE_A, 'a'), VALVE_B_STUCK: (Input.VALVE_B, 'b')}


class MotorRuntime:
    """The motor driver core: the command, plant, measurement and loop clock stages.

    Parameters
    ----------
    params : MotorParams
        Model parameters.
    config : NodeConfig
        Loop settings.
    topics : Mapping[Input, str], optional
        Names of the inputs to use in messages (the node passes its resolved topic
        names); default: the relative topic names.
    wall_clock : callable, optional
        Monotonic wall clock in integer ns, for the achieved real-time factor
        (default :func:`time.monotonic_ns`).
    rng : random.Random, optional
        Draws how far the publication times move to escape late ticks
        (:mod:`airmotor_sim.driver.loop_clock`; default: seeded by the operating system).
    """

    def __init__(self, params: MotorParams, config: NodeConfig,
                 topics: Mapping[Input, str] | None = None,
                 wall_clock: Callable[[], int] = time.monotonic_ns,
                 rng: random.Random | None = None) -> None:
        #: The parameters in force (ParameterError for a motor the node cannot integrate).
        self.parameters = MotorNodeParameters(params, config)
        self.stats = LoopStats()
        self._log = EventLog()
        if self.parameters.warning:
            self._log.add('warn', self.parameters.warning)
        self.plant = Plant(params, PlantSettings.of(config), self._log)
        self.inputs = CommandStage(CommandSettings.of(config, params),
                                   {i: (topics or {}).get(i, i.value) for i in Input},
                                   self._log)
        self.measurement = Measurement(SensorSettings.of(config))
        self.loop_clock = LoopClock(ClockSettings.of(config), self.stats, self._log,
                                    wall_clock, rng or random.Random())
        self.faults = Faults()
        #: Set by the node while its clock follows an external ``/clock`` (the node
        #: clock need not run at the wall clock's pace): then every period is ticked.
        self.external_clock = False
        #: The last sample handed out for publishing (None before the first).
        self.last_publication: Sample | None = None
        self._pending: MotorNodeParameters | None = None
        self._report_mark: ReportMark | None = None
        self._may_batch = self._batching_allowed()

    def _batching_allowed(self) -> bool:
        """Whether the stages' settings let the loop batch ticks (faults and the clock aside)."""
        clock = self.loop_clock.settings
        return clock.batch_ticks and not (clock.publish_clock or self.inputs.needs_every_period
                                          or self.measurement.observes_ticks)

    # The stages' state, as the node and the tools read it ------------------------------

    @property
    def params(self) -> MotorParams:
        """The model parameters in force (the plant's)."""
        return self.plant.params

    @property
    def config(self) -> NodeConfig:
        """The loop settings in force."""
        return self.parameters.config

    @property
    def state(self) -> MotorState:
        """The motor's state now."""
        return self.plant.state

    @state.setter
    def state(self, state: MotorState) -> None:
        self.plant.state = state

    @property
    def command(self) -> ValveCommand:
        """The inputs the model integrates with now (watchdog, clamping, dead time and
        stuck valves applied)."""
        return self.inputs.command

    @property
    def awaiting_answer(self) -> bool:
        """Lockstep: True while a valve topic has not answered the last published state
        (:attr:`CommandStage.awaiting_answer
        <airmotor_sim.driver.command.CommandStage.awaiting_answer>`)."""
        return self.inputs.awaiting_answer

    @property
    def clock_ns(self) -> int:
        """Time of the last tick in ns (0 before the first): the simulated clock's reading."""
        last = self.loop_clock.last_tick_ns
        return 0 if last is None else last

    @property
    def batches_ticks(self) -> bool:
        """True when the loop may tick once per publication
        (:mod:`airmotor_sim.driver.loop_clock`)."""
        return self._may_batch and not (self.plant.needs_every_period or self.external_clock)

    # Inputs --------------------------------------------------------------------------

    def receive(self, which: Input, value: float, now_ns: int) -> None:
        """Take the value of an input that arrived at ``now_ns``; it acts from the next
        tick on (:meth:`CommandStage.receive
        <airmotor_sim.driver.command.CommandStage.receive>`)."""
        self.inputs.receive(which, value, now_ns)

    def lockstep_timed_out(self, waited: float) -> None:
        """Lockstep: no answer within ``waited`` s of wall time; carry on with the last
        command, unpaced, until the next valve command (:mod:`airmotor_sim.driver.command`)."""
        self.inputs.lockstep_timed_out(waited, self.state.t)

    def hold(self) -> None:
        """Close both valves and hold the model's time until the next tick.

        For a managed node leaving and entering the active state: the valves close,
        the watchdog and lockstep forget the last command, and on the node clock the
        next tick starts the loop timing afresh instead of integrating the time held
        (on the simulated clock time did not advance). State and load torque stay.
        """
        self.inputs.hold()
        if not self.loop_clock.settings.publish_clock:
            self.loop_clock.forget()

    # Parameters ----------------------------------------------------------------------

    def request(self, params: MotorParams, config: NodeConfig) -> None:
        """Schedule complete new parameters and loop settings to take effect at the start
        of the next tick (or of a :meth:`catch_up`); ParameterError now for a motor the
        node cannot integrate (:class:`MotorNodeParameters`)."""
        self._pending = MotorNodeParameters(params, config)

    def _apply_pending(self) -> None:
        new, old = self._pending, self.parameters
        self._pending = None
        changes = new.changes_from(old)
        params, config = new.params, new.config
        if new.warning and (params, config.physics_rate) != (old.params,
                                                              old.config.physics_rate):
            self._log.add('warn', new.warning)
        self.plant.configure(params, PlantSettings.of(config), self.command)
        self.parameters = new
        self.loop_clock.configure(ClockSettings.of(config))
        if changes:
            self._log.add('info', 'parameters applied: ' + ', '.join(changes))
        self.inputs.configure(CommandSettings.of(config, params))
        self._may_batch = self._batching_allowed()

    # The loop ------------------------------------------------------------------------

    def tick(self, now_ns: int, due_wall_ns: int | None = None) -> Sample | None:
        """Run one tick of the physics loop at node-clock time ``now_ns``: apply pending
        parameters, advance the state by the time elapsed since the previous tick
        (:mod:`airmotor_sim.driver.loop_clock` for late and dropped time) and return the
        measurement to publish, stamped ``now_ns``, if a publication is due (else None).
        On an external clock ``due_wall_ns`` is the wall time of the clock update that
        made the tick due, by which the tick is judged late or not
        (:meth:`LoopClock.account <airmotor_sim.driver.loop_clock.LoopClock.account>`)."""
        if self._pending is not None:
            self._apply_pending()
        loop_clock = self.loop_clock
        wall_ns = loop_clock.wall_clock()
        if loop_clock.last_tick_ns is None:
            loop_clock.start(now_ns, wall_ns)
            if self._report_mark is None:
                self._report_mark = self._mark(now_ns)
            return self._end_tick(now_ns, self.batches_ticks, advanced=False)
        if loop_clock.jumped(now_ns, wall_ns):
            self.restart_timing(now_ns)
            return self._end_tick(now_ns, self.batches_ticks, advanced=False)
        start_ns = loop_clock.last_tick_ns
        duration = loop_clock.account(now_ns, wall_ns, due_wall_ns)
        if duration is None:
            return None
        self.inputs.release_due(start_ns)
        batched = self.batches_ticks
        self._integrate(now_ns, duration, batched)
        return self._end_tick(now_ns, batched, advanced=True)

    def tick_simulated(self) -> Sample | None:
        """Run one tick on the simulated clock: advance it and the state by one period
        (the first tick is at time 0 and publishes the initial state); return as
        :meth:`tick`."""
        last = self.loop_clock.last_tick_ns
        if last is None:
            return self.tick(0)
        return self.tick(last + self.loop_clock.settings.physics_period_ns)

    def _end_tick(self, now_ns: int, batched: bool, advanced: bool) -> Sample | None:
        sample = self._publication(now_ns)
        self.loop_clock.end_tick(now_ns, batched, advanced)
        return sample

    def _integrate(self, until_ns: int, duration: float, batched: bool) -> None:
        """Advance the state by ``duration`` s to the clock time ``until_ns``.

        If the watchdog's deadline falls in the interval, the valves close from the
        start of the physics period it falls in (with a tick per period: from the
        start of the tick).
        """
        loop_clock = self.loop_clock
        self.stats.periods += duration / loop_clock.settings.physics_period if batched else 1.0
        deadline = self.inputs.watchdog_deadline_ns()
        if deadline is not None and deadline < until_ns:
            first = loop_clock.periods_before(deadline)
            if 0.0 < first < duration:
                self._advance(first)
                duration -= first
            self.inputs.run_watchdog(until_ns)
        self._advance(duration)
        loop_clock.last_tick_ns = until_ns

    def _advance(self, duration: float) -> None:
        """Integrate the plant over ``duration`` s; after a non-finite state (which the
        plant replaced by the initial one) close the valves."""
        if not self.plant.advance(self.inputs.command, duration, self.clock_ns):
            self.inputs.close_valves()
            self.measurement.restart()

    def next_tick_delay(self, now_ns: int) -> float:
        """Return the time in s from ``now_ns`` until the next tick is due (0: now): with
        batched ticks until the next publication, at most
        :data:`~airmotor_sim.driver.loop_clock.MAX_BATCH` after the last tick; else until
        one physics period after the last tick."""
        return self.loop_clock.next_tick_delay(now_ns)

    @property
    def next_tick_due_ns(self) -> int | None:
        """The clock time at which the next tick is due (None: at once, the first tick)."""
        return self.loop_clock.due_ns

    def catch_up(self, now_ns: int) -> None:
        """With batched ticks, run the physics periods due by ``now_ns`` now.

        Called before anything that changes what is integrated takes effect, so that it
        acts from the period it arrived in (:mod:`airmotor_sim.driver.loop_clock`,
        "Batched ticks"; a change that arrives at a tick's time acts from the tick
        before). Parameters requested before are applied first, as the first tick after
        their request would. Nothing is done with a tick per period, before the first
        tick, or over an interval the next tick must judge
        (:meth:`LoopClock.catch_up_until
        <airmotor_sim.driver.loop_clock.LoopClock.catch_up_until>`).
        """
        if self.loop_clock.last_tick_ns is None or not self.batches_ticks:
            return
        if self._pending is not None:
            self._apply_pending()
            if not self.batches_ticks:
                return
        until_ns = self.loop_clock.catch_up_until(now_ns)
        if until_ns is not None:
            self._integrate(until_ns, (until_ns - self.loop_clock.last_tick_ns) / _NS,
                            batched=True)

    def restart_timing(self, now_ns: int, cause: str = '') -> None:
        """Take a jump of the node clock to ``now_ns``: restart the timing there.

        The time since the last tick is not integrated and not counted as late or
        dropped; the publish grid restarts; the clock times the stages keep move by
        the jump. One warning says by how much the clock jumped (and why: ``cause``, if
        given). Called by :meth:`tick` for a jump it sees, and by the node for one rclpy
        reports (a change of time source is seen even when the times are close).
        """
        jump = self.loop_clock.restart_timing(now_ns, cause)
        if jump is None:
            return
        self.inputs.shift(jump)
        self.measurement.restart()
        self._log.shift(jump)
        if self._report_mark is not None:
            self._report_mark = replace(self._report_mark,
                                        clock_ns=self._report_mark.clock_ns + jump)

    def _publication(self, now_ns: int) -> Sample | None:
        measurement = self.measurement
        truth = None
        if measurement.observes_ticks:
            truth = self.sample(now_ns)
            measurement.observe(truth)
        if not self.loop_clock.publication_due(now_ns):
            return None
        sample = measurement.publish(truth or self.sample(now_ns))
        if sample is None:
            return None
        self.stats.publications += 1
        self.inputs.published()
        self.last_publication = sample
        return sample

    # Resets and faults ---------------------------------------------------------------

    def reset(self) -> MotorState:
        """Go back to the initial state with both valves closed, clear a latched error
        and every injected fault; return the new state. The load torque is kept: it is
        the environment's, not the driver's."""
        for name in self.faults.active:
            self.set_fault(name, False)
        self.plant.reset()
        self.inputs.close_valves()
        self.measurement.restart()
        self._log.add('info', 'reset to the initial state, valves closed')
        return self.state

    def set_fault(self, name: str, injected: bool) -> str:
        """Inject (``injected`` True) or clear fault ``name``; it acts from the next tick
        on, applied by the stage it affects (:data:`airmotor_sim.driver.faults.FAULT_TABLE`).

        A change is logged once (an event); setting a fault to what it is changes
        nothing. Returns what was done, one line (the answer of the node's service).
        Raises :class:`~airmotor_sim.driver.faults.UnknownFaultError` (nothing changes)
        if ``name`` is not a fault.
        """
        if not self.faults.set(name, injected):
            return f'{name} already {"injected" if injected else "clear"}'
        fault = FAULT_TABLE[name]
        if fault.stage is Stage.COMMAND:            # a stuck valve: its spool stops
            which, valve = _STUCK[name]
            self.inputs.stick(which, self.plant.hold_spool(valve) if injected else None)
        else:
            stage = self.plant if fault.stage is Stage.PLANT else self.measurement
            stage.set_fault(name, injected)
        text = (f'fault injected: {name} ({fault.description})' if injected
                else f'fault cleared: {name}')
        self._log.add('warn' if injected else 'info', text)
        return text

    # Outputs -------------------------------------------------------------------------

    def sample(self, stamp_ns: int) -> Sample:
        """Return the current state's outputs stamped ``stamp_ns``."""
        return self.plant.sample(stamp_ns, self.inputs.command)

    def drain_events(self) -> list[LogEvent]:
        """Return and forget the events since the last call."""
        return self._log.drain()

    def _mark(self, now_ns: int) -> ReportMark:
        stats = self.stats
        return ReportMark(now_ns, stats.ticks, stats.periods, stats.publications,
                          self.plant.air_consumed()[0], stats.dropped, self.state.t,
                          self.loop_clock.wall_clock())

    def diagnostics(self, now_ns: int, clock_silence: float = 0.0) -> Diagnostics:
        """Summarise the loop and the motor since the previous call, at node-clock time
        ``now_ns``: the status of :func:`~airmotor_sim.driver.diagnostics.report`; the
        window's longest interval and percentile restart afterwards. On an external
        clock ``clock_silence`` is the wall time in s since ``/clock`` last moved
        (inf: never)."""
        supplied, exhausted = self.plant.air_consumed()
        now_mark = self._mark(now_ns)
        mark, self._report_mark = self._report_mark or now_mark, now_mark
        stage, plant = self.inputs, self.plant
        command = stage.command
        status = report(ReportInputs(
            params=self.params, config=self.config, stats=self.stats, previous=mark,
            now=now_mark, state=self.state, command=command,
            outputs=plant.model.outputs(self.state, command), supplied=supplied,
            exhausted=exhausted, watchdog=stage.watchdog_status(),
            command_age=stage.command_age(now_ns), lockstep=stage.lockstep_status(),
            last_tick_ns=self.loop_clock.last_tick_ns, batched=self.batches_ticks,
            loop_rate_setting=self.loop_clock.loop_rate(self.batches_ticks),
            recoveries=plant.recoveries, latched_error=plant.latched_error,
            watchdog_tripped=stage.watchdog_tripped, faults=self.faults.active,
            supply_pressure=plant.supply_pressure, external_clock=self.external_clock,
            clock_silence=clock_silence))
        self.stats.longest_interval = 0.0
        self.stats.recent_intervals.clear()
        return status
