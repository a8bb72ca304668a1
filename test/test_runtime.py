"""The motor driver core without ROS: time keeping, publishing, watchdog, inputs, faults."""

from __future__ import annotations

import math

import pytest

from airmotor_sim.config_schema import ParameterError
from airmotor_sim.driver.diagnostics import Level
from airmotor_sim.driver.events import LOG_THROTTLE_INTERVAL, LogEvent
from airmotor_sim.driver.loop_clock import MAX_CATCH_UP
from airmotor_sim.driver.node_config import NodeConfig
from airmotor_sim.driver.runtime import Input, MotorRuntime
from airmotor_sim.physics.integrators import AdaptiveIntegrator, FixedStepIntegrator
from airmotor_sim.physics.model import MotorState, ValveCommand
from airmotor_sim.physics.params import MotorParams

MS = 1_000_000
FORWARD = {Input.VALVE_A: 0.002, Input.VALVE_B: -0.002}


def make_runtime(config: NodeConfig = NodeConfig(), **params: object) -> MotorRuntime:
    return MotorRuntime(MotorParams(**params).validated(), config.validated())


def command(runtime: MotorRuntime, inputs: dict, now_ns: int) -> None:
    for which, value in inputs.items():
        runtime.receive(which, value, now_ns)


def run(runtime: MotorRuntime, start_ns: int, stop_ns: int, step_ns: int = MS,
        inputs: dict | None = None) -> list:
    """Tick every step_ns in [start_ns, stop_ns], sending inputs before each tick."""
    samples = []
    for now in range(start_ns, stop_ns + 1, step_ns):
        if inputs:
            command(runtime, inputs, now)
        sample = runtime.tick(now)
        if sample is not None:
            samples.append(sample)
    return samples


def test_irregular_ticks_integrate_exactly_the_elapsed_clock_time() -> None:
    # A publication every period: each tick is due at the next publication, on its grid
    # (a period after the last tick, 0.5 ms after the early one at 0.5 ms).
    runtime = make_runtime(NodeConfig(publish_rate=1000.0))
    command(runtime, FORWARD, 0)
    intervals_ms = [1, 1, 4, 1, 0.5, 7, 1, 1, 2, 1] * 20    # 2, 4, 7 ms are late (> 1.5)
    now = 0
    runtime.tick(now)
    for interval in intervals_ms:
        now += round(interval * MS)
        runtime.tick(now)
    total = now / 1e9
    assert runtime.state.t == pytest.approx(total, abs=1e-12)
    assert runtime.stats.ticks == len(intervals_ms)
    assert runtime.stats.late_ticks == 3 * 20
    assert runtime.stats.lateness == pytest.approx(20 * (0.003 + 0.0065 + 0.001))
    assert runtime.stats.dropped == 0.0
    values = dict(runtime.diagnostics(now).values)
    assert float(values['clock time of the state [s]']) == pytest.approx(total, abs=1e-6)
    assert float(values['simulated time [s]']) == pytest.approx(total, abs=1e-6)
    # The same trajectory as one offline integration over the same time.
    reference = FixedStepIntegrator(runtime.model, 1e-4).advance(
        runtime.model.initial_state(), ValveCommand(0.002, -0.002), total)
    assert runtime.state.phi == pytest.approx(reference.phi, rel=1e-6)
    assert runtime.state.omega == pytest.approx(reference.omega, rel=1e-6)
    assert runtime.state.p_a == pytest.approx(reference.p_a, rel=1e-6)


def test_diagnostics_report_the_99th_percentile_tick_interval_of_the_window() -> None:
    runtime = make_runtime()
    now = 0
    runtime.tick(now)
    runtime.diagnostics(now)
    for i in range(1000):                     # ten 5 ms ticks among 990 of 1 ms
        now += (5 if i % 100 == 7 else 1) * MS
        runtime.tick(now)
    values = dict(runtime.diagnostics(now).values)
    assert values['tick interval p99 [s]'] == '0.005000'
    for _ in range(100):
        now += MS
        runtime.tick(now)
    assert dict(runtime.diagnostics(now).values)['tick interval p99 [s]'] == '0.001000'


def stalled_runtime(config: NodeConfig = NodeConfig()) -> tuple[MotorRuntime, list[int]]:
    """A runtime whose wall clock the test moves (a stall moves it with the node clock)."""
    wall = [0]
    return MotorRuntime(MotorParams().validated(), config.validated(),
                        wall_clock=lambda: wall[0]), wall


def test_an_interval_beyond_the_catch_up_bound_is_cut_and_counted_as_dropped() -> None:
    runtime, wall = stalled_runtime()
    runtime.tick(0)
    wall[0] = 1000 * MS                  # the process was stopped for 1 s of wall time
    runtime.tick(1000 * MS)
    assert runtime.state.t == pytest.approx(MAX_CATCH_UP)
    assert runtime.stats.dropped == pytest.approx(1.0 - MAX_CATCH_UP)
    assert runtime.stats.late_ticks == 1
    report = runtime.diagnostics(1000 * MS)
    assert report.level == Level.WARN and 'dropped' in report.message


def test_publications_follow_publish_rate_on_tick_times() -> None:
    runtime = make_runtime(NodeConfig(physics_rate=1000.0, publish_rate=100.0))
    samples = run(runtime, 0, 1000 * MS)
    assert len(samples) == 101                        # t = 0, 10, ..., 1000 ms
    stamps = [s.stamp_ns for s in samples]
    assert all(b - a == 10 * MS for a, b in zip(stamps, stamps[1:]))
    # Late ticks (every 3 ms) still give a publication on the first tick past each
    # deadline, stamped with that tick's time, at the configured mean rate.
    late = run(make_runtime(), 0, 999 * MS, step_ns=3 * MS)
    assert len(late) == 100
    assert all(s.stamp_ns % (3 * MS) == 0 for s in late)


def test_watchdog_closes_the_valves_once_and_a_command_resumes() -> None:
    runtime = make_runtime(NodeConfig(command_timeout=0.1))
    run(runtime, 0, 50 * MS, inputs=FORWARD)
    runtime.drain_events()
    run(runtime, 51 * MS, 300 * MS)
    events = runtime.drain_events()
    assert [e.level for e in events] == ['warn']
    assert 'no valve command for 0.1 s' in events[0].text
    assert runtime.command == ValveCommand(0.0, 0.0, 0.0)
    assert runtime.diagnostics(300 * MS).level == Level.WARN
    runtime.receive(Input.VALVE_A, 0.001, 301 * MS)
    assert runtime.drain_events() == [LogEvent('info', 'valve commands resumed (valve_a/command)')]
    assert runtime.command == ValveCommand(0.001, 0.0, 0.0)   # B stays closed


def test_zero_command_timeout_disables_the_watchdog() -> None:
    runtime = make_runtime(NodeConfig(command_timeout=0.0))
    run(runtime, 0, 10 * MS, inputs=FORWARD)
    run(runtime, 11 * MS, 2000 * MS, step_ns=10 * MS)
    assert runtime.command == ValveCommand(0.002, -0.002, 0.0)
    assert dict(runtime.diagnostics(2000 * MS).values)['watchdog'] == 'disabled'


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
def test_non_finite_input_is_ignored_with_a_throttled_warning(bad: float) -> None:
    runtime = make_runtime()
    command(runtime, {Input.VALVE_A: 0.002, Input.LOAD_TORQUE: 0.1}, 0)
    for i in range(50):                               # 50 bad values within 49 ms
        runtime.receive(Input.VALVE_A, bad, i * MS)
    runtime.receive(Input.LOAD_TORQUE, bad, 10 * MS)
    assert runtime.command == ValveCommand(0.002, 0.0, 0.1)
    events = runtime.drain_events()
    assert [e.level for e in events] == ['warn', 'warn']
    assert f'ignored non-finite value {bad!r} on valve_a/command (keeping 0.002)' == events[0].text
    assert 'on load_torque' in events[1].text
    runtime.receive(Input.VALVE_A, bad, round(LOG_THROTTLE_INTERVAL * 1e9))
    (event,) = runtime.drain_events()
    assert event.text.endswith('(49 more since the last such warning)')


def test_spool_beyond_the_limit_is_clamped_with_a_warning() -> None:
    runtime = make_runtime(max_spool_displacement=0.003)
    runtime.receive(Input.VALVE_B, -0.01, 0)
    assert runtime.command.valve_b == -0.003
    (event,) = runtime.drain_events()
    assert event.level == 'warn' and 'clamped -0.01 m on valve_b/command to -0.003 m' in event.text


def test_parameter_change_applies_on_the_next_tick_and_keeps_the_state() -> None:
    runtime, unchanged = make_runtime(), make_runtime()
    for r in (runtime, unchanged):
        run(r, 0, 200 * MS, inputs=FORWARD)
    before = runtime.state
    runtime.request(runtime.params.replace(supply_pressure=400000.0), runtime.config)
    assert runtime.params.supply_pressure == 600000.0        # not before the tick
    run(runtime, 201 * MS, 201 * MS, inputs=FORWARD)
    assert runtime.params.supply_pressure == 400000.0
    assert runtime.drain_events()[-1].text == 'parameters applied: supply_pressure = 400000.0 Pa'
    # Continuous across the change: one 1 ms step from the same state.
    assert runtime.state.phi == pytest.approx(before.phi + before.omega * 1e-3, rel=1e-3)
    assert runtime.state.omega == pytest.approx(before.omega, rel=0.05)
    run(runtime, 202 * MS, 700 * MS, inputs=FORWARD)
    run(unchanged, 201 * MS, 700 * MS, inputs=FORWARD)
    assert runtime.state.omega < 0.9 * unchanged.state.omega


def test_reset_returns_to_the_initial_state_and_keeps_counting_air() -> None:
    runtime = make_runtime(initial_pressure_a=200000.0)
    run(runtime, 0, 100 * MS, inputs={**FORWARD, Input.LOAD_TORQUE: -0.05})
    supplied = runtime.air_consumed()[0]
    assert supplied > 0.0 and runtime.state.omega > 10.0
    state = runtime.reset()
    assert state.x[:4] == (0.0, 0.0, 200000.0, 101325.0)
    assert runtime.command == ValveCommand(0.0, 0.0, -0.05)    # load is kept
    assert runtime.air_consumed()[0] == supplied
    assert dict(runtime.diagnostics(100 * MS).values)['last valve command age [s]'] == 'never'


def test_non_finite_state_closes_valves_resets_and_latches_error_until_reset() -> None:
    # A corrupted state (a NaN pressure) that no integration step can continue from.
    runtime = make_runtime()
    command(runtime, FORWARD, 0)
    run(runtime, 0, 2 * MS)
    x = runtime.state.x
    runtime.state = MotorState(runtime.state.t, (*x[:2], math.nan, *x[3:]), runtime.state.mode)
    run(runtime, 3 * MS, 5 * MS)
    events = runtime.drain_events()
    assert events[0].level == 'error' and 'non-finite' in events[0].text
    assert 'valves closed and state reset' in events[0].text
    assert runtime.recoveries >= 1
    assert runtime.state.is_finite() and runtime.state.omega == 0.0
    assert runtime.command == ValveCommand(0.0, 0.0, 0.0)
    report = runtime.diagnostics(5 * MS)
    assert report.level == Level.ERROR and 'non-finite' in report.message
    runtime.reset()
    assert runtime.diagnostics(6 * MS).level == Level.OK


def test_a_load_no_real_time_step_can_follow_ends_the_tick_with_a_fault() -> None:
    # 1e12 N m: every step is cut by the error estimate; above the node's shortest step
    # (RK4_MIN_STEP_FRACTION of max_step) a tick took about 10^7 steps, a minute of wall
    # time. Now the tick ends at once with the recovery of a non-finite state.
    runtime = make_runtime()
    run(runtime, 0, MS)
    command(runtime, {Input.LOAD_TORQUE: 1e12, Input.VALVE_A: 0.003}, MS)
    run(runtime, 2 * MS, 3 * MS)
    events = runtime.drain_events()
    assert events and events[0].level == 'error', events
    assert 'no step down to the shortest allowed' in events[0].text
    assert runtime.state.is_finite() and runtime.latched_error is not None
    # The load stays, so every tick ends so: one error a second, not one a tick.
    run(runtime, 4 * MS, 1500 * MS)
    events = [e for e in runtime.drain_events() if e.level == 'error']
    # Logged at 2 ms, then at 1002 ms: the ticks at 3 ... 1001 ms left out.
    assert len(events) == 1 and events[0].text.endswith('(999 more since the last such error)')
    runtime.reset()
    run(runtime, 1501 * MS, 1502 * MS)
    assert [e.level for e in runtime.drain_events()] == ['info', 'error']   # at once
    # The same input at a step the node can follow is integrated: 1 N m against stiction.
    runtime = make_runtime()
    command(runtime, {Input.LOAD_TORQUE: 1.0, Input.VALVE_A: 0.003}, 0)
    run(runtime, 0, 20 * MS)
    assert runtime.latched_error is None and runtime.state.is_finite()


def test_a_motor_too_stiff_to_integrate_in_real_time_is_refused() -> None:
    """viscous_friction / inertia = 9e10 1/s: RK4 would need 4.5e7 steps per 1 ms tick."""
    with pytest.raises(ParameterError, match="'inertia' = 1e-12: too small for the node: "
                                             r'viscous_friction / inertia is 9e\+10 1/s'):
        make_runtime(inertia=1e-12)
    runtime = make_runtime()
    assert runtime.drain_events() == []                 # the default motor: no warning


#: A small motor (B = 30 mm, 12 vanes): small chambers, fast gas.
SMALL_MOTOR = {'vanes': 12, 'body_radius': 0.03, 'eccentricity': 0.004, 'rotor_radius': 0.026,
               'vane_length': 0.042, 'sealing_angle': 0.33}


@pytest.mark.parametrize('params, message', [
    ({'valve_bandwidth': 10000.0, 'valve_damping': 10.0},
     ("'valve_bandwidth' = 10000.0: too large for the node: the valve spools' rate is "
      r'1.26e\+06 1/s, which needs RK4 steps of 1.6e-06 s or shorter, 628 per tick')),
    ({**SMALL_MOTOR, 'thermal_model': 'energy', 'heat_transfer': 1000.0},
     ("'heat_transfer' = 1000.0: too large for the node: the wall heat exchange's rate is "
      r'4.\d\de\+05 1/s')),
])
def test_a_motor_whose_valves_or_wall_heat_are_too_fast_for_real_time_is_refused(
        params: dict, message: str) -> None:
    """The spools' and the wall heat's rates (pressure_stiffness_k's parts) last while
    the motor runs: beyond 2e5 RK4 steps per second the node could not keep up."""
    with pytest.raises(ParameterError, match=message):
        make_runtime(**params)
    runtime = make_runtime(**{**params, 'valve_bandwidth': 500.0, 'heat_transfer': 10.0})
    assert runtime.drain_events() == []


def test_a_motor_whose_valve_flow_is_stiff_is_integrated_with_a_warning() -> None:
    """A port ten times as wide: near the port pressure RK4 needs ~3 us steps, 343 per
    tick; the node warns at start and at a parameter change that brings it."""
    wide = {'port_width_a': 0.03, 'max_spool_displacement': 0.01}
    runtime = make_runtime(**wide)
    (event,) = runtime.drain_events()
    assert event.level == 'warn' and '343 per tick at physics_rate 1000 Hz' in event.text
    command(runtime, {Input.VALVE_A: 0.01, Input.VALVE_B: -0.002}, 0)
    run(runtime, 0, 100 * MS)
    reference = AdaptiveIntegrator(runtime.model, rtol=1e-10).advance(
        runtime.model.initial_state(), runtime.command, 0.1)
    assert runtime.state.p_a == pytest.approx(reference.p_a, abs=100.0)
    assert runtime.state.omega == pytest.approx(reference.omega, rel=1e-4)
    plain = make_runtime()
    plain.request(MotorParams(**wide).validated(), plain.config)
    run(plain, 0, 1 * MS)
    assert [e.level for e in plain.drain_events()] == ['warn', 'info']


def test_diagnostics_report_rates_flows_and_model_options() -> None:
    runtime = make_runtime(vanes=5)
    run(runtime, 0, 10 * MS)
    runtime.diagnostics(10 * MS)
    run(runtime, 11 * MS, 1010 * MS, inputs=FORWARD)
    report = runtime.diagnostics(1010 * MS)
    values = dict(report.values)
    assert report.level == Level.OK
    assert float(values['physics rate [Hz]']) == pytest.approx(1000.0)
    assert float(values['publish rate [Hz]']) == pytest.approx(100.0)
    assert values['vanes'] == '5' and values['vane_transition'] == 'paper'
    assert float(values['air consumption [kg/s]']) > 1e-3
    assert float(values['mass flow A [kg/s]']) > 0.0 > float(values['mass flow B [kg/s]'])
    v_total = float(values['volume A [m^3]']) + float(values['volume B [m^3]'])
    assert v_total == pytest.approx(runtime.model.geometry.total_volume, rel=1e-6)


def test_publish_rate_change_applies_on_the_next_tick() -> None:
    runtime = make_runtime()
    run(runtime, 0, 100 * MS)
    runtime.request(runtime.params, NodeConfig(publish_rate=500.0).validated())
    samples = run(runtime, 101 * MS, 200 * MS)
    assert 45 <= len(samples) <= 51                     # every 2 ms instead of every 10 ms
    assert runtime.drain_events()[-1].text == 'parameters applied: publish_rate = 500.0 Hz'


def test_clock_jumping_back_restarts_the_timing_without_integrating() -> None:
    runtime = make_runtime(NodeConfig(command_timeout=0.2))
    command(runtime, FORWARD, 0)
    run(runtime, 0, 100 * MS, inputs=FORWARD)
    before = runtime.state
    assert runtime.tick(50 * MS) is not None            # publishes the unchanged state
    assert runtime.state is before
    (event,) = runtime.drain_events()
    assert event.level == 'warn' and 'jumped back by 0.050000 s' in event.text
    runtime.tick(51 * MS)
    assert runtime.state.t == pytest.approx(before.t + 1e-3)
    # The watchdog counts from the last command on the new time line: it trips 0.2 s
    # after it, not 0.2 s after the old time line's last command came round again.
    run(runtime, 52 * MS, 240 * MS, step_ns=2 * MS)
    assert runtime.command.valve_a == FORWARD[Input.VALVE_A]
    run(runtime, 242 * MS, 260 * MS, step_ns=2 * MS)
    assert runtime.command.valve_a == 0.0


@pytest.mark.parametrize('jump_s', [5000.0, 1.8e9, 0.3])
def test_a_forward_clock_jump_beyond_the_catch_up_bound_restarts_the_timing(jump_s) -> None:
    # An external /clock starting at 5000 s, use_sim_time switched off (to ~1.8e9 s):
    # the node clock moves on, the wall clock does not. Nothing late, nothing dropped.
    runtime, wall = stalled_runtime(NodeConfig(command_timeout=0.5))
    run(runtime, 0, 100 * MS, inputs=FORWARD)           # wall time stands still: 0.1 s
    runtime.diagnostics(100 * MS)
    runtime.drain_events()
    stats = (runtime.stats.late_ticks, runtime.stats.lateness, runtime.stats.dropped)
    before = runtime.state
    jumped = 100 * MS + round(jump_s * 1e9)
    sample = runtime.tick(jumped)
    assert sample is not None and sample.stamp_ns == jumped       # the grid restarts here
    assert runtime.state is before                                 # not integrated
    (event,) = runtime.drain_events()
    assert event == LogEvent('warn', f'node clock jumped forward by {jump_s:.6f} s; '
                                     'restarting the loop timing')
    samples = run(runtime, jumped + MS, jumped + 300 * MS, inputs=FORWARD)
    assert [s.stamp_ns - jumped for s in samples] == [k * 10 * MS for k in range(1, 31)]
    assert runtime.state.t == pytest.approx(before.t + 0.3)
    assert (runtime.stats.late_ticks, runtime.stats.lateness, runtime.stats.dropped) == stats
    assert runtime.command.valve_a == FORWARD[Input.VALVE_A]       # watchdog not tripped
    values = dict(runtime.diagnostics(jumped + 300 * MS).values)
    assert float(values['physics rate [Hz]']) == pytest.approx(1000.0, rel=0.01)
    assert runtime.drain_events() == []


def test_a_jump_the_node_is_told_of_restarts_the_timing_with_its_cause() -> None:
    runtime = make_runtime()
    run(runtime, 0, 10 * MS)
    runtime.restart_timing(5 * MS, 'use_sim_time on: the node clock follows /clock')
    (event,) = runtime.drain_events()
    assert event.text == ('node clock jumped back by 0.005000 s (use_sim_time on: the node '
                          'clock follows /clock); restarting the loop timing')
    before = runtime.state.t
    runtime.tick(6 * MS)
    assert runtime.state.t == pytest.approx(before + 1e-3)


def sim_runtime(wall_ns: list[int] | None = None, **config: object) -> MotorRuntime:
    clock = (lambda: wall_ns[0]) if wall_ns is not None else None
    node_config = NodeConfig(publish_clock=True, **config).validated()
    if clock is None:
        return MotorRuntime(MotorParams().validated(), node_config)
    return MotorRuntime(MotorParams().validated(), node_config, wall_clock=clock)


def test_simulated_ticks_advance_exactly_one_period_from_zero() -> None:
    runtime = sim_runtime()
    command(runtime, FORWARD, 0)
    samples = [runtime.tick_simulated() for _ in range(1001)]
    published = [s for s in samples if s is not None]
    assert runtime.clock_ns == 1000 * MS
    assert runtime.state.t == pytest.approx(1.0, abs=1e-12)
    assert [s.stamp_ns for s in published] == [k * 10 * MS for k in range(101)]
    assert runtime.stats.late_ticks == 0 and runtime.stats.dropped == 0.0
    # The same state as ticking the node clock on the same 1 ms grid.
    reference = make_runtime()
    command(reference, FORWARD, 0)
    run(reference, 0, 1000 * MS)
    assert runtime.state.phi == reference.state.phi
    assert runtime.state.p_a == reference.state.p_a


def test_achieved_real_time_factor_is_simulated_over_wall_time() -> None:
    wall = [0]
    runtime = sim_runtime(wall, real_time_factor=5.0)
    runtime.tick_simulated()
    runtime.diagnostics(runtime.clock_ns)
    for _ in range(1000):                   # 1 s simulated in 0.25 s of wall time
        wall[0] += 250_000
        runtime.tick_simulated()
    report = runtime.diagnostics(runtime.clock_ns)
    values = dict(report.values)
    assert float(values['real time factor']) == pytest.approx(4.0)
    assert values['real time factor setting'] == '5'
    assert values['clock'] == 'simulated, on /clock'
    assert report.level is Level.WARN       # 4 < 0.9 * 5
    assert report.message == 'slower than real_time_factor = 5: achieved 4.000'
    for _ in range(1000):                   # then on pace
        wall[0] += 200_000
        runtime.tick_simulated()
    report = runtime.diagnostics(runtime.clock_ns)
    assert float(dict(report.values)['real time factor']) == pytest.approx(5.0)
    assert report.level is Level.OK


def test_lockstep_awaits_both_valves_after_each_publication() -> None:
    runtime = sim_runtime(lockstep=True)
    assert runtime.tick_simulated() is not None         # the state at t = 0
    assert runtime.awaiting_answer
    runtime.receive(Input.VALVE_A, 0.002, runtime.clock_ns)
    runtime.receive(Input.LOAD_TORQUE, 0.1, runtime.clock_ns)
    assert runtime.awaiting_answer                      # valve_b still missing
    runtime.receive(Input.VALVE_B, math.nan, runtime.clock_ns)   # an answer, if a bad one
    assert not runtime.awaiting_answer
    assert runtime.command.valve_b == 0.0
    for _ in range(9):
        assert runtime.tick_simulated() is None and not runtime.awaiting_answer
    assert runtime.tick_simulated() is not None and runtime.awaiting_answer   # t = 10 ms
    assert dict(runtime.diagnostics(runtime.clock_ns).values)['lockstep'] == 'on'


def test_lockstep_timeout_runs_free_until_a_valve_command_arrives() -> None:
    runtime = sim_runtime(lockstep=True)
    runtime.receive(Input.VALVE_A, 0.002, 0)
    runtime.tick_simulated()
    runtime.drain_events()
    runtime.lockstep_timed_out(1.0)
    assert not runtime.awaiting_answer
    [event] = runtime.drain_events()
    assert event.level == 'warn'
    assert event.text == ('lockstep: no command on valve_a/command, valve_b/command within 1 s '
                          '(lockstep_timeout) answering the state at t = 0.000000 s; carrying '
                          'on with the last command (valve_a = 0.002 m, valve_b = 0 m) until '
                          'the controller answers')
    samples = [runtime.tick_simulated() for _ in range(30)]
    assert sum(s is not None for s in samples) == 3 and not runtime.awaiting_answer
    assert dict(runtime.diagnostics(runtime.clock_ns).values)['lockstep'].startswith(
        'running free')
    runtime.receive(Input.VALVE_B, -0.002, runtime.clock_ns)
    assert runtime.drain_events() == [
        LogEvent('info', 'lockstep resumed: valve_b/command answered')]
    samples = [runtime.tick_simulated() for _ in range(10)]
    assert samples[-1] is not None and runtime.awaiting_answer


def test_watchdog_runs_on_the_simulated_clock() -> None:
    runtime = sim_runtime(command_timeout=0.05)
    runtime.tick_simulated()
    command(runtime, FORWARD, runtime.clock_ns)
    for _ in range(50):
        runtime.tick_simulated()
    assert runtime.command.valve_a == 0.002
    runtime.tick_simulated()                          # 51 ms of simulated time
    assert runtime.command.valve_a == 0.0


def test_a_watchdog_turned_off_is_warned_about_at_start_and_when_set() -> None:
    off = make_runtime(NodeConfig(command_timeout=0.0))
    (event,) = off.drain_events()
    assert event.level == 'warn' and event.text.startswith(
        'command_timeout = 0: the valve watchdog is off')
    on = make_runtime()
    assert on.drain_events() == []
    on.request(on.params, on.config.replace(command_timeout=0.0))
    on.tick(0)
    applied, warning = on.drain_events()
    assert applied.text == 'parameters applied: command_timeout = 0.0 s'
    assert warning == event
