"""The wall-clock schedule of the physics loop (no ROS)."""

from __future__ import annotations

import math
import os
import threading

import pytest

from airmotor_sim.driver.pacing import ClockFollower, Pacer, request_time_slice, time_slice


class FakeClock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_ticks_on_time_keep_a_fixed_grid_of_period_over_factor() -> None:
    clock = FakeClock()
    pacer = Pacer(clock)
    assert pacer.delay(1e-3, 1.0) == pytest.approx(1e-3)
    clock.now += 1e-3
    assert pacer.delay(1e-3, 4.0) == pytest.approx(0.25e-3)     # period / factor
    clock.now += 0.35e-3                            # woke 0.1 ms late
    assert pacer.delay(1e-3, 4.0) == pytest.approx(0.25e-3 - 0.1e-3)


def test_factor_zero_never_waits() -> None:
    clock = FakeClock()
    pacer = Pacer(clock)
    assert [pacer.delay(1e-3, 0.0) for _ in range(3)] == [0.0, 0.0, 0.0]


def test_a_short_lag_is_made_up_within_catch_up_a_long_one_restarts_the_grid() -> None:
    clock = FakeClock()
    pacer = Pacer(clock)
    pacer.delay(1e-3, 5.0)                          # due at 100.0002
    clock.now += 0.0101                             # 10 ms late: inside 50 ms catch-up
    delays = [pacer.delay(1e-3, 5.0, catch_up=0.05) for _ in range(50)]
    assert delays[:49] == [0.0] * 49                # 49 ticks back to back make it up
    assert delays[49] == pytest.approx(0.1e-3)
    clock.now += 1.0                                # 1 s late: beyond it
    assert pacer.delay(1e-3, 5.0, catch_up=0.05) == 0.0
    assert pacer.delay(1e-3, 5.0, catch_up=0.05) == pytest.approx(0.2e-3)   # new grid


def test_without_catch_up_a_tick_one_period_late_restarts_the_grid() -> None:
    clock = FakeClock()
    pacer = Pacer(clock)
    pacer.delay(1e-3, 1.0)
    clock.now += 0.0035                             # 2.5 periods late
    assert pacer.delay(1e-3, 1.0) == 0.0
    assert pacer.delay(1e-3, 1.0) == pytest.approx(1e-3)


def test_a_thread_gets_the_time_slice_it_asks_for_and_stays_on_normal_scheduling() -> None:
    asked: dict[str, object] = {}
    requested, done = threading.Event(), threading.Event()

    def physics() -> None:
        asked['taken'] = request_time_slice(300_000)
        asked['nice'] = os.getpriority(os.PRIO_PROCESS, 0)
        requested.set()
        done.wait(5.0)
        # The kernel clamps a request to its bounds, 0.1 to 100 ms.
        asked['clamped'] = request_time_slice(10) and time_slice()

    thread = threading.Thread(target=physics)
    thread.start()
    try:
        assert requested.wait(5.0)
        assert asked['taken'] is True
        assert time_slice(thread.native_id) == 300_000
        assert os.sched_getscheduler(thread.native_id) == os.SCHED_OTHER
        assert asked['nice'] == os.getpriority(os.PRIO_PROCESS, 0)
        assert time_slice() != 300_000                # only that thread's slice changed
    finally:
        done.set()
        thread.join()
    assert asked['clamped'] == 100_000


def test_a_clock_follower_gives_the_wall_time_of_the_update_that_reached_the_due_time(
        ) -> None:
    wall = [1_000]
    follower = ClockFollower(lambda: wall[0])
    assert follower.silence() == math.inf                 # never moved
    for clock_ns in (10, 20, 30):
        follower.moved(clock_ns)
        wall[0] += 100
    # Came before the call: the first update at or past the due time.
    assert follower.wait_until(15, timeout=0.0) == 1_100
    assert follower.wait_until(30, timeout=0.0) == 1_200
    assert follower.wait_until(31, timeout=0.0) is None  # not yet
    assert follower.silence() == pytest.approx(100e-9)
    follower.moved(5)                                     # back: a new timeline
    assert follower.wait_until(5, timeout=0.0) == 1_300


def test_a_clock_follower_wakes_its_waiter_on_an_update_or_a_wake() -> None:
    follower = ClockFollower()
    results: list = []
    waiter = threading.Thread(target=lambda: results.append(follower.wait_until(100, 30.0)))
    waiter.start()
    follower.moved(50)                                    # not yet due: it waits on
    follower.moved(100)
    waiter.join(30.0)
    assert len(results) == 1 and results[0] is not None
    follower.wake()                                       # before the call: taken by it
    assert follower.wait_until(1_000, 30.0) is None
