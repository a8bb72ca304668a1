"""The loop clock alone (airmotor_sim.driver.loop_clock): late and dropped time, clock
jumps, the catch-up grid, the publish grid and its escape moves."""

from __future__ import annotations

import random

import pytest

from airmotor_sim.driver.diagnostics import LoopStats
from airmotor_sim.driver.events import EventLog
from airmotor_sim.driver.loop_clock import (
    ESCAPE_WINDOW,
    MAX_BATCH,
    MAX_CATCH_UP,
    ClockSettings,
    LoopClock,
)
from airmotor_sim.driver.node_config import NodeConfig

MS = 1_000_000


def clock(config: NodeConfig = NodeConfig(), start_ns: int = 0,
          wall: list[int] | None = None) -> tuple[LoopClock, LoopStats, EventLog]:
    stats, log = LoopStats(), EventLog()
    wall = wall if wall is not None else [0]
    loop = LoopClock(ClockSettings.of(config), stats, log, lambda: wall[0],
                     random.Random(1))
    loop.start(start_ns, 0)
    return loop, stats, log


def test_the_settings_are_the_stages_sub_table_of_the_node_config() -> None:
    settings = ClockSettings.of(NodeConfig(physics_rate=500.0, publish_rate=50.0))
    assert (settings.physics_period_ns, settings.publish_period_ns) == (2 * MS, 20 * MS)
    assert settings.physics_period == 0.002 and settings.batch_ticks


def test_a_tick_is_late_beyond_half_a_period_and_the_excess_of_the_bound_dropped() -> None:
    loop, stats, _ = clock()
    assert loop.account(1 * MS, 0) == pytest.approx(0.001) and not loop.late
    loop.last_tick_ns = 1 * MS
    assert loop.account(2 * MS + MS // 2, 0) == pytest.approx(0.0015) and not loop.late
    loop.last_tick_ns = 2 * MS + MS // 2
    assert loop.account(4 * MS, 0) == pytest.approx(0.0015) and not loop.late
    loop.last_tick_ns = 4 * MS
    assert loop.account(5 * MS + MS // 2 + 1, 0) == pytest.approx(0.0015, abs=1e-9)
    assert loop.late and stats.late_ticks == 1
    loop.last_tick_ns = 5 * MS + MS // 2 + 1
    assert loop.account(2000 * MS, 0) == MAX_CATCH_UP
    assert stats.dropped == pytest.approx(1.9945 - MAX_CATCH_UP, abs=1e-8)
    assert loop.account(2000 * MS, 0) is None                 # no time passed: nothing
    assert stats.ticks == 5


def test_a_clock_jump_is_one_that_outruns_the_wall_clock_or_goes_back() -> None:
    wall = [0]
    loop, _, log = clock(start_ns=10 * MS, wall=wall)
    assert loop.jumped(9 * MS, 0)
    assert not loop.jumped(10 * MS + round(MAX_CATCH_UP * 1e9), 0)
    assert loop.jumped(10 * MS + round(MAX_CATCH_UP * 1e9) + 1, 0)
    wall[0] = 1000 * MS                                       # a stall: both moved
    assert not loop.jumped(1010 * MS, wall[0])
    assert loop.restart_timing(5000 * MS, 'use_sim_time') == 4990 * MS
    assert loop.last_tick_ns == 5000 * MS
    (event,) = log.drain()
    assert event.text == ('node clock jumped forward by 4.990000 s (use_sim_time); '
                          'restarting the loop timing')
    loop.forget()
    assert loop.restart_timing(0, '') is None and log.drain() == []


def test_catch_up_runs_to_the_last_whole_period_before_the_arrival() -> None:
    loop, _, _ = clock()
    assert loop.catch_up_until(1 * MS) is None                # within the first period
    assert loop.catch_up_until(3 * MS + 1) == 3 * MS
    assert loop.catch_up_until(3 * MS) == 2 * MS              # the period it arrived in
    assert loop.catch_up_until(round(MAX_CATCH_UP * 1e9) + 1) is None
    assert loop.periods_before(2 * MS + MS // 2) == 0.002


def test_the_publish_grid_keeps_its_rate_and_restarts_when_far_behind() -> None:
    loop, _, _ = clock(NodeConfig(publish_rate=100.0))
    assert loop.publication_due(0)
    assert not loop.publication_due(9 * MS)
    assert loop.publication_due(12 * MS)                      # late: the grid stays
    assert not loop.publication_due(19 * MS)
    assert loop.publication_due(20 * MS)
    assert loop.publication_due(55 * MS)                      # more than a period behind
    assert not loop.publication_due(64 * MS) and loop.publication_due(65 * MS)


def test_batched_the_next_tick_is_due_at_the_next_publication_at_most_max_batch_on() -> None:
    loop, _, _ = clock(NodeConfig(publish_rate=1.0))
    loop.publication_due(0)
    loop.end_tick(0, batched=True, advanced=False)
    assert loop.next_tick_delay(0) == MAX_BATCH
    assert loop.loop_rate(batched=True) == 1.0 / MAX_BATCH
    loop.end_tick(0, batched=False, advanced=False)
    assert loop.next_tick_delay(0) == 0.001 and loop.loop_rate(batched=False) == 1000.0
    loop.forget()
    assert loop.next_tick_delay(10 * MS) == 0.0


def test_too_many_late_batched_ticks_move_the_publish_grid_once_per_window() -> None:
    loop, stats, log = clock()
    now = 0
    loop.publication_due(now)
    loop.end_tick(now, batched=True, advanced=False)
    for _ in range(2 * ESCAPE_WINDOW):
        now += 12 * MS                                        # 2 ms late every time
        loop.account(now, 0)
        loop.last_tick_ns = now
        loop.publication_due(now)
        loop.end_tick(now, batched=True, advanced=True)
    assert stats.grid_moves == 2
    texts = [e.text for e in log.drain()]
    assert len(texts) == 2 and texts[0].startswith(f'100 of the last {ESCAPE_WINDOW} ticks '
                                                   'were late: publication times moved')


def test_on_an_external_clock_a_tick_is_judged_from_the_update_that_made_it_due() -> None:
    loop, stats, _ = clock()
    assert loop.due_ns == 1 * MS
    # A 100 Hz /clock: 10 ms per update. The tick 0.2 ms after the update is on time,
    # one 0.7 ms after it late by 0.7 ms, whatever the interval on the clock.
    assert loop.account(10 * MS, 5 * MS + 200_000, due_wall_ns=5 * MS) == pytest.approx(0.01)
    assert not loop.late
    loop.last_tick_ns = 10 * MS
    loop.account(20 * MS, 15 * MS + 700_000, due_wall_ns=15 * MS)
    assert loop.late and stats.late_ticks == 1
    assert stats.lateness == pytest.approx(0.0007)
    loop.forget()
    assert loop.due_ns is None
