"""The command stage alone (airmotor_sim.driver.command): clamping, non-finite inputs, the
watchdog, the dead time, stuck valves and the lockstep account; and through the runtime,
the dead time cleared by the watchdog."""

from __future__ import annotations

import pytest

from airmotor_sim.driver.command import (
    WATCHDOG_OFF,
    CommandDeadTime,
    CommandSettings,
    CommandStage,
    Input,
)
from airmotor_sim.driver.events import EventLog
from airmotor_sim.driver.node_config import NodeConfig
from airmotor_sim.driver.runtime import MotorRuntime
from airmotor_sim.physics.model import ValveCommand
from airmotor_sim.physics.params import MotorParams

MS = 1_000_000
TOPICS = {i: i.value for i in Input}


def stage(**settings: object) -> tuple[CommandStage, EventLog]:
    config = NodeConfig(**settings)
    log = EventLog()
    return CommandStage(CommandSettings.of(config, MotorParams()), TOPICS, log), log


def test_the_settings_are_the_stages_sub_table_of_the_node_config_and_the_params() -> None:
    settings = CommandSettings.of(NodeConfig(command_timeout=0.2, command_delay=0.01),
                                  MotorParams(max_spool_displacement=0.004))
    assert settings == CommandSettings(command_timeout=0.2, command_delay=0.01,
                                       lockstep=False, max_spool_displacement=0.004)


def test_a_command_beyond_the_stroke_is_clamped_and_a_non_finite_one_ignored() -> None:
    commands, log = stage()
    limit = MotorParams().max_spool_displacement
    commands.receive(Input.VALVE_A, 1.0, 0)
    commands.receive(Input.VALVE_B, -1.0, 0)
    assert commands.command == ValveCommand(limit, -limit, 0.0)
    commands.receive(Input.VALVE_A, float('nan'), MS)
    assert commands.command.valve_a == limit
    texts = [e.text for e in log.drain()]
    assert len(texts) == 3 and texts[2].startswith('ignored non-finite value nan on '
                                                   'valve_a/command')
    commands.receive(Input.LOAD_TORQUE, 5.0, MS)              # a torque is not clamped
    assert commands.command.load_torque == 5.0


def test_the_command_is_built_once_per_change() -> None:
    commands, _ = stage()
    first = commands.command
    assert commands.command is first
    commands.receive(Input.VALVE_A, 0.001, 0)
    assert commands.command is not first and commands.command.valve_a == 0.001


def test_the_watchdog_trips_after_its_deadline_and_a_command_resumes_control() -> None:
    commands, log = stage(command_timeout=0.1)
    assert commands.watchdog_deadline_ns() is None            # armed, no command yet
    assert commands.watchdog_status() == 'armed, no command yet'
    commands.receive(Input.VALVE_A, 0.002, 10 * MS)
    assert commands.watchdog_deadline_ns() == 110 * MS
    commands.run_watchdog(110 * MS)                           # at the deadline: not yet
    assert commands.command.valve_a == 0.002 and not commands.watchdog_tripped
    commands.run_watchdog(111 * MS)
    assert commands.command.valve_a == 0.0 and commands.watchdog_tripped
    assert commands.watchdog_status() == 'tripped: valves closed'
    assert commands.watchdog_deadline_ns() is None
    commands.receive(Input.VALVE_A, 0.001, 200 * MS)
    assert not commands.watchdog_tripped and commands.command.valve_a == 0.001
    assert [e.level for e in log.drain()] == ['warn', 'info']


def test_a_watchdog_at_zero_is_off_and_said_so() -> None:
    commands, log = stage(command_timeout=0.0)
    assert log.drain() == [WATCHDOG_OFF]
    commands.receive(Input.VALVE_A, 0.002, 0)
    assert commands.watchdog_deadline_ns() is None and commands.watchdog_status() == 'disabled'
    on, log = stage()
    on.configure(CommandSettings.of(NodeConfig(command_timeout=0.0), MotorParams()))
    assert log.drain() == [WATCHDOG_OFF]


def test_delayed_commands_act_over_the_first_tick_starting_after_their_delay() -> None:
    commands, _ = stage(command_delay=0.005)
    commands.receive(Input.VALVE_A, 0.002, 1 * MS)
    commands.release_due(5 * MS)
    assert commands.command.valve_a == 0.0
    commands.release_due(6 * MS)
    assert commands.command.valve_a == 0.002
    assert commands.needs_every_period


def test_the_dead_time_queue_moves_with_a_clock_jump_and_empties_when_cleared() -> None:
    dead_time = CommandDeadTime(0.01)
    dead_time.push(Input.VALVE_A, 0.001, 0)
    dead_time.push(Input.VALVE_B, 0.002, 5 * MS)
    dead_time.shift(100 * MS)
    assert dead_time.due(109 * MS) == []
    assert dead_time.due(110 * MS) == [(Input.VALVE_A, 0.001)]
    dead_time.clear()
    assert dead_time.due(10_000 * MS) == []


def test_a_stuck_valve_holds_its_opening_through_commands_and_the_watchdog() -> None:
    commands, _ = stage(command_timeout=0.1)
    commands.receive(Input.VALVE_B, -0.001, 0)
    commands.stick(Input.VALVE_B, -0.0015)
    commands.receive(Input.VALVE_B, 0.002, MS)
    assert commands.command.valve_b == -0.0015
    commands.run_watchdog(200 * MS)
    assert commands.watchdog_tripped and commands.command.valve_b == -0.0015
    commands.stick(Input.VALVE_B, None)
    assert commands.command.valve_b == 0.0                    # the watchdog's closing


def test_lockstep_awaits_both_valves_and_runs_free_after_a_timeout() -> None:
    commands, log = stage(publish_clock=True, lockstep=True)
    commands.published()
    commands.receive(Input.VALVE_A, 0.001, 0)
    commands.receive(Input.LOAD_TORQUE, 0.1, 0)               # not an answer
    assert commands.awaiting_answer
    commands.lockstep_timed_out(1.0, 0.25)
    assert not commands.awaiting_answer
    assert commands.lockstep_status() == 'running free: no answer within lockstep_timeout'
    commands.published()                                      # running free: no wait
    assert not commands.awaiting_answer
    commands.receive(Input.VALVE_B, 0.0, MS)
    assert commands.lockstep_status() == 'on'
    texts = [e.text for e in log.drain()]
    assert texts[0].startswith('lockstep: no command on valve_b/command within 1 s')
    assert 'at t = 0.250000 s' in texts[0]
    assert texts[1] == 'lockstep resumed: valve_b/command answered'


@pytest.mark.parametrize('hold', [True, False])
def test_closing_forgets_the_command_and_holding_forgets_the_lockstep_answer(hold) -> None:
    commands, _ = stage(publish_clock=True, lockstep=True, command_delay=0.01)
    commands.receive(Input.VALVE_A, 0.002, 0)
    commands.receive(Input.LOAD_TORQUE, 0.3, 0)
    commands.published()
    commands.hold() if hold else commands.close_valves()
    commands.release_due(100 * MS)                            # the queue was dropped
    assert commands.command == ValveCommand(0.0, 0.0, 0.3)    # the load stays
    assert commands.command_age(MS) == 'never'
    assert commands.awaiting_answer is not hold


def test_command_delay_is_cleared_when_the_watchdog_closes_the_valves() -> None:
    runtime = MotorRuntime(MotorParams(),
                           NodeConfig(publish_clock=True, command_delay=0.4,
                                      command_timeout=0.2))
    runtime.tick_simulated()
    runtime.receive(Input.VALVE_A, 0.002, runtime.clock_ns)
    for _ in range(600):
        runtime.tick_simulated()
    assert runtime.command.valve_a == 0.0                   # tripped at 0.2 s, never opened
    assert runtime.state.omega == 0.0
