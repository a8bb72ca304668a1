"""The driver's event log (airmotor_sim.driver.events): events in order, throttling of a
recurring message with the count left out, and its times moved by a clock jump."""

from __future__ import annotations

from airmotor_sim.driver.events import LOG_THROTTLE_INTERVAL, EventLog, LogEvent

INTERVAL_NS = round(LOG_THROTTLE_INTERVAL * 1e9)
KEY = ('valve_a', 'clamped')


def test_events_are_drained_in_order_once() -> None:
    log = EventLog()
    log.add('info', 'one')
    log.add_event(LogEvent('warn', 'two'))
    assert log.drain() == [LogEvent('info', 'one'), LogEvent('warn', 'two')]
    assert log.drain() == []


def test_a_recurring_message_goes_out_once_per_interval_with_the_count_left_out() -> None:
    log = EventLog()
    for now_ns in (0, 1, INTERVAL_NS - 1):
        log.throttled('warn', KEY, now_ns, 'clamped')
    log.throttled('error', ('state', 'non-finite'), 5, 'broken')     # another key: out
    log.throttled('warn', KEY, INTERVAL_NS, 'clamped')
    assert [e.text for e in log.drain()] == [
        'clamped', 'broken', 'clamped (2 more since the last such warning)']
    log.throttled('warn', KEY, 2 * INTERVAL_NS, 'clamped')
    assert [e.text for e in log.drain()] == ['clamped']


def test_a_forgotten_key_goes_out_at_once_and_a_jump_moves_the_throttles() -> None:
    log = EventLog()
    log.throttled('error', KEY, 0, 'broken')
    log.forget(KEY)
    log.throttled('error', KEY, 1, 'broken')
    log.shift(10 * INTERVAL_NS)
    log.throttled('error', KEY, 10 * INTERVAL_NS, 'broken')           # within the interval
    log.throttled('error', KEY, 11 * INTERVAL_NS + 1, 'broken')
    assert [e.text for e in log.drain()] == [
        'broken', 'broken', 'broken (1 more since the last such error)']
