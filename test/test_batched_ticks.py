"""Batched ticks: the loop ticks once per publication and publishes what a tick per
physics period publishes (airmotor_sim.driver.runtime, "Batched ticks")."""

from __future__ import annotations

import random
from typing import Callable

import pytest

from airmotor_sim.driver.diagnostics import LOOP_BATCHED, LOOP_PER_PERIOD
from airmotor_sim.driver.faults import LEAK, SUPPLY_LOSS, VALVE_B_STUCK
from airmotor_sim.driver.loop_clock import ESCAPE_LATE_FRACTION, ESCAPE_WINDOW, MAX_CATCH_UP
from airmotor_sim.driver.node_config import NodeConfig
from airmotor_sim.driver.runtime import Input, MotorRuntime
from airmotor_sim.physics.params import MotorParams

MS = 1_000_000
US = 1_000

Event = tuple[int, Callable[[MotorRuntime, int], object]]


def receive(which: Input, value: float) -> Callable[[MotorRuntime, int], object]:
    return lambda runtime, now: runtime.receive(which, value, now)


#: What a controller and an operator do to the motor over 150 ms, at times between the
#: periods and on them: inputs, a parameter change, a reset, a fault injected and
#: cleared, and 65.3 ms after the last valve command the watchdog's deadline, between
#: two periods, with the rotor turning.
SCENARIO: list[Event] = [
    (0, receive(Input.VALVE_A, 0.002)),
    (0, receive(Input.VALVE_B, -0.002)),
    (3_400 * US, receive(Input.VALVE_A, 0.001)),
    (17_250 * US, receive(Input.VALVE_B, -0.003)),
    (24 * MS, receive(Input.VALVE_A, 0.0025)),             # at a tick of the period grid
    (33_900 * US, receive(Input.LOAD_TORQUE, -0.2)),
    (41_700 * US, lambda runtime, now: runtime.request(
        runtime.params.replace(supply_pressure=500_000.0), runtime.config)),
    (52_200 * US, lambda runtime, now: runtime.reset()),
    (52_200 * US, receive(Input.VALVE_A, -0.002)),
    (55_500 * US, receive(Input.VALVE_B, 0.002)),
    (60_500 * US, lambda runtime, now: runtime.set_fault(VALVE_B_STUCK, True)),
    (66_600 * US, lambda runtime, now: runtime.set_fault(VALVE_B_STUCK, False)),
    (71 * MS, receive(Input.VALVE_A, 0.003)),
    (71 * MS, receive(Input.VALVE_B, -0.002)),
]
#: max_step 1e-4 s, not the node's default 1e-3: the two loops place their RK4 steps
#: differently (a tick per period starts each period at max_step, a batched tick goes on
#: from a step the error estimate cut), which at 1e-3 s differs by the integrator's own
#: error, up to 2e-5 in speed; at 1e-4 s that stays far below the 1e-5 the comparison
#: needs to see a change acting one period off.
CONFIG = NodeConfig(command_timeout=0.0653, max_step=1e-4)
STOP = 150 * MS


def per_period(events: list[Event], config: NodeConfig = CONFIG) -> tuple[MotorRuntime, list]:
    """A tick every period; what arrives before a tick is taken before it."""
    runtime = MotorRuntime(MotorParams(), config)
    runtime.external_clock = True            # a tick per period whatever else is set
    assert not runtime.batches_ticks
    pending, samples = list(events), []
    for now in range(0, STOP + 1, MS):
        while pending and pending[0][0] <= now:
            pending.pop(0)[1](runtime, now)
        if (sample := runtime.tick(now)) is not None:
            samples.append(sample)
    return runtime, samples


def batched(events: list[Event], config: NodeConfig = CONFIG) -> tuple[MotorRuntime, list]:
    """As motor_node drives it: a tick when next_tick_delay says, the periods due run
    before each change (catch_up)."""
    runtime = MotorRuntime(MotorParams(), config)
    assert runtime.batches_ticks
    pending, samples, now = list(events), [], 0
    while now <= STOP:
        if (sample := runtime.tick(now)) is not None:
            samples.append(sample)
        due = now + round(runtime.next_tick_delay(now) * 1e9)
        while pending and pending[0][0] <= due:
            at, change = pending.pop(0)
            runtime.catch_up(at)
            change(runtime, at)
        now = due
    return runtime, samples


def test_batched_ticks_publish_what_a_tick_per_period_publishes() -> None:
    reference, expected = per_period(SCENARIO)
    runtime, samples = batched(SCENARIO)
    assert runtime.stats.ticks == STOP // (10 * MS)            # one per publication
    assert reference.stats.ticks == STOP // MS
    assert [s.stamp_ns for s in samples] == [s.stamp_ns for s in expected]
    assert len(samples) == 16
    # To the integrator's tolerance: a batched tick integrates its periods in one call,
    # so the steps fall differently (a change acting one period off: 1e-3 and more).
    for sample, reference_sample in zip(samples, expected):
        for name in ('position', 'velocity', 'effort', 'pressure_a', 'pressure_b'):
            assert getattr(sample, name) == pytest.approx(
                getattr(reference_sample, name), rel=1e-5, abs=1e-6), (sample.stamp_ns, name)
    # The scenario did what it says: the supply pressure changed, the fault came and
    # went, and the watchdog closed the valves (from the period of its deadline, 136.3
    # ms) with the rotor turning.
    assert runtime.params.supply_pressure == 500_000.0
    events = [e.text for e in runtime.drain_events()]
    assert any('fault cleared: valve_b_stuck' in text for text in events)
    assert any('no valve command for 0.0653 s' in text for text in events)
    assert runtime.command.valve_a == 0.0
    assert abs(expected[-3].velocity) > 10.0         # the sample at 130 ms


def test_changes_between_ticks_act_from_their_period_not_from_the_next_tick() -> None:
    # The same valve step at 3.4 ms: integrated from 3 ms, it has moved the rotor by the
    # tick at 10 ms; had it waited for that tick it would not have.
    step = [(0, receive(Input.VALVE_B, -0.002)), (3_400 * US, receive(Input.VALVE_A, 0.002))]
    late = [(0, receive(Input.VALVE_B, -0.002)), (10 * MS, receive(Input.VALVE_A, 0.002))]
    runtime, samples = batched(step)
    _, waited = batched(late)
    _, expected = per_period(step)
    assert samples[1].stamp_ns == 10 * MS
    assert samples[1].pressure_a == pytest.approx(expected[1].pressure_a, rel=1e-9)
    assert samples[1].pressure_a > waited[1].pressure_a + 1000.0


def test_catch_up_runs_only_whole_periods_before_the_arrival_and_only_when_batching() -> None:
    runtime = MotorRuntime(MotorParams(), CONFIG)
    runtime.catch_up(5 * MS)                       # before the first tick: nothing
    assert runtime.clock_ns == 0 and runtime.state.t == 0.0
    runtime.receive(Input.VALVE_A, 0.002, 0)
    runtime.tick(0)
    runtime.catch_up(MS)                           # a change at the end of the first period
    assert runtime.state.t == 0.0
    runtime.catch_up(3_700 * US)
    assert runtime.state.t == pytest.approx(0.003, abs=1e-15)
    assert runtime.clock_ns == 3 * MS
    runtime.catch_up(3_900 * US)                   # still in the same period
    assert runtime.state.t == pytest.approx(0.003, abs=1e-15)
    runtime.catch_up(round((MAX_CATCH_UP + 0.01) * 1e9))     # for the next tick to judge
    assert runtime.clock_ns == 3 * MS
    runtime.external_clock = True                  # a tick per period: the tick does it
    runtime.catch_up(8 * MS)
    assert runtime.clock_ns == 3 * MS


def test_catch_up_applies_parameters_requested_before_it() -> None:
    runtime = MotorRuntime(MotorParams(), CONFIG)
    runtime.tick(0)
    runtime.request(runtime.params.replace(supply_pressure=400_000.0),
                    runtime.config.replace(publish_rate=50.0))
    runtime.catch_up(4_500 * US)
    assert runtime.params.supply_pressure == 400_000.0
    assert runtime.config.publish_rate == 50.0
    assert runtime.clock_ns == 4 * MS


def test_a_batched_tick_is_late_when_it_comes_half_a_period_after_its_publication() -> None:
    runtime = MotorRuntime(MotorParams(), CONFIG)
    runtime.tick(0)
    assert runtime.next_tick_delay(0) == pytest.approx(0.010)
    assert runtime.next_tick_delay(4 * MS) == pytest.approx(0.006)
    runtime.tick(10_400 * US)                      # 0.4 ms after it was due: on time
    assert runtime.stats.late_ticks == 0
    assert runtime.next_tick_delay(10_400 * US) == pytest.approx(0.0096)   # the grid holds
    runtime.tick(20_600 * US)                      # 0.6 ms after: late
    assert runtime.stats.late_ticks == 1
    assert runtime.stats.lateness == pytest.approx(0.0006)
    runtime.tick(29 * MS)                          # early (a slow clock): not late, no sample
    assert runtime.stats.late_ticks == 1
    assert runtime.next_tick_delay(29 * MS) == pytest.approx(0.001)


@pytest.mark.parametrize('wake_up_us', [100, 900])
def test_batched_ticks_keep_the_publish_rate_at_a_publication_per_physics_period(
        wake_up_us: int) -> None:
    # Every wake-up comes wake_up_us after it was due (a sleep overshoots): the next tick
    # is still due on the publish grid, less than a period later, not a period after
    # the wake-up (which published at 1 / (1 ms + wake-up)).
    runtime = MotorRuntime(MotorParams(),
                           NodeConfig(publish_rate=1000.0, max_step=1e-3))
    assert runtime.batches_ticks
    runtime.tick(0)
    now, stamps = 0, []
    while now < 1_000 * MS:
        now += round(runtime.next_tick_delay(now) * 1e9) + wake_up_us * US
        if (sample := runtime.tick(now)) is not None:
            stamps.append(sample.stamp_ns)
    assert len(stamps) == 1000
    assert {stamp % MS for stamp in stamps} == {wake_up_us * US}
    assert runtime.stats.late_ticks == (1000 if wake_up_us > 500 else 0)
    assert runtime.state.t == pytest.approx(now / 1e9)


def run_late(runtime: MotorRuntime, ticks: int, late_every: int, start: int = 0) -> int:
    """Tick ``ticks`` times when due, every ``late_every``-th 0.6 ms after (0: never);
    return the clock time of the last tick."""
    now = start
    for k in range(1, ticks + 1):
        now += round(runtime.next_tick_delay(now) * 1e9)
        now += 600 * US if late_every and k % late_every == 0 else 0
        runtime.tick(now)
    return now


def stamps_of(runtime: MotorRuntime, now: int, ticks: int) -> list[int]:
    """The stamps of the publications of ``ticks`` more ticks on time."""
    stamps = []
    for _ in range(ticks):
        now += round(runtime.next_tick_delay(now) * 1e9)
        if (sample := runtime.tick(now)) is not None:
            stamps.append(sample.stamp_ns)
    return stamps


@pytest.mark.parametrize('late_every, moves', [(4, 1), (5, 0), (0, 0)])
def test_after_too_many_late_ticks_the_publication_times_move(late_every: int,
                                                              moves: int) -> None:
    # A quarter late (beyond ESCAPE_LATE_FRACTION) moves them; a fifth (at it) does not.
    assert 1 / 4 > ESCAPE_LATE_FRACTION >= 1 / 5
    runtime = MotorRuntime(MotorParams(), CONFIG,
                           rng=random.Random(7))
    runtime.tick(0)
    now = run_late(runtime, ESCAPE_WINDOW, late_every)
    assert runtime.stats.grid_moves == moves
    events = [e.text for e in runtime.drain_events()]
    moved = [text for text in events if 'publication times moved' in text]
    assert len(moved) == moves
    stamps = stamps_of(runtime, now, 3)
    intervals = [b - a for a, b in zip([now] + stamps, stamps)]
    if moves:
        shift = random.Random(7).randint(1, 9) * MS
        assert moved[0] == (f'{ESCAPE_WINDOW // 4} of the last {ESCAPE_WINDOW} ticks were '
                            f'late: publication times moved {shift / MS:g} ms later, away '
                            'from what keeps the cores busy then')
        # One interval longer by the move (less the lateness of the last tick, which the
        # grid absorbs), then the publish period again.
        assert intervals[0] == 10 * MS + shift - 600 * US and intervals[1:] == [10 * MS] * 2
    else:
        assert intervals[1:] == [10 * MS] * 2
    assert dict(runtime.diagnostics(now).values)['publication times moved'] == str(moves)


def test_the_publication_times_move_at_most_once_per_window_and_not_per_period() -> None:
    runtime = MotorRuntime(MotorParams(), CONFIG)
    runtime.tick(0)
    now = run_late(runtime, ESCAPE_WINDOW - 1, 1)
    assert runtime.stats.grid_moves == 0                 # not before the window is full
    run_late(runtime, ESCAPE_WINDOW + 1, 1, now)
    assert runtime.stats.grid_moves == 2
    # A tick per period (and a publish period of one physics period) keeps them.
    for runtime in (MotorRuntime(MotorParams(), CONFIG),
                    MotorRuntime(MotorParams(),
                                 NodeConfig(publish_rate=1000.0))):
        runtime.external_clock = runtime.config.publish_rate == 100.0
        runtime.tick(0)
        run_late(runtime, 2 * ESCAPE_WINDOW, 1)
        assert runtime.stats.late_ticks == 2 * ESCAPE_WINDOW
        assert runtime.stats.grid_moves == 0


def test_a_low_publish_rate_still_ticks_every_max_batch() -> None:
    runtime = MotorRuntime(MotorParams(), NodeConfig(publish_rate=2.0))
    runtime.tick(0)
    assert runtime.next_tick_delay(0) == pytest.approx(0.1)
    assert dict(runtime.diagnostics(0).values)['loop rate setting [Hz]'] == '10'


@pytest.mark.parametrize('batched_ticks', [True, False])
def test_diagnostics_say_how_the_loop_ticks_and_count_physics_periods(
        batched_ticks: bool) -> None:
    runtime = MotorRuntime(MotorParams(), CONFIG)
    runtime.external_clock = not batched_ticks
    runtime.receive(Input.VALVE_A, 0.002, 0)
    now = 0
    runtime.tick(now)
    runtime.diagnostics(now)
    while now < 1000 * MS:
        now += round(runtime.next_tick_delay(now) * 1e9)
        runtime.receive(Input.VALVE_A, 0.002, now)
        runtime.tick(now)
    values = dict(runtime.diagnostics(now).values)
    assert values['loop'] == (LOOP_BATCHED if batched_ticks else LOOP_PER_PERIOD)
    assert float(values['loop rate [Hz]']) == pytest.approx(100.0 if batched_ticks else 1000.0)
    assert values['loop rate setting [Hz]'] == ('100' if batched_ticks else '1000')
    assert float(values['physics rate [Hz]']) == pytest.approx(1000.0)
    assert float(values['publish rate [Hz]']) == pytest.approx(100.0)
    assert values['late ticks'] == '0'


@pytest.mark.parametrize('config, fault, expected', [
    (NodeConfig(), None, True),
    (NodeConfig(encoder_counts_per_rev=4096, velocity_noise_std=0.1), None, True),
    (NodeConfig(), LEAK, True),
    (NodeConfig(), VALVE_B_STUCK, True),
    (NodeConfig(publish_rate=1000.0), None, True),
    (NodeConfig(publish_clock=True), None, False),
    (NodeConfig(publish_clock=True, lockstep=True), None, False),
    (NodeConfig(command_delay=0.002), None, False),
    (NodeConfig(pressure_sensor_bandwidth=100.0), None, False),
    (NodeConfig(sensor_delay=0.002), None, False),
    (NodeConfig(), SUPPLY_LOSS, False),
    (NodeConfig(batch_ticks=False), None, False),
])
def test_every_period_is_ticked_where_the_state_of_every_period_is_used(
        config: NodeConfig, fault: str | None, expected: bool) -> None:
    runtime = MotorRuntime(MotorParams(), config)
    if fault:
        runtime.set_fault(fault, True)
    assert runtime.batches_ticks is expected
    runtime.external_clock = True
    assert runtime.batches_ticks is False
