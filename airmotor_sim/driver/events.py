"""What the driver core has to say, as events the node logs: one log shared by the stages.

The core never logs itself (it has no logger without ROS): each stage appends
:class:`LogEvent` s to the one :class:`EventLog` of its runtime, and the node drains
and logs them after each call. A cause that recurs (bad input on one topic, a
non-finite state every tick) would flood the log: :meth:`EventLog.throttled` lets
such a message through at most once per :data:`LOG_THROTTLE_INTERVAL` of the node
clock, with the count of those left out.
"""

from __future__ import annotations

from dataclasses import dataclass

#: A repeated warning or error (bad input on one topic, a non-finite state every tick)
#: is logged at most once per this many s, with the count of those left out.
LOG_THROTTLE_INTERVAL = 1.0
_THROTTLE_NS = round(LOG_THROTTLE_INTERVAL * 1_000_000_000)


@dataclass(frozen=True)
class LogEvent:
    """Something the node should log.

    Attributes
    ----------
    level : str
        'info', 'warn' or 'error'.
    text : str
        The message.
    """

    level: str
    text: str


@dataclass
class _Throttle:
    last_ns: int | None = None
    suppressed: int = 0


class EventLog:
    """The events of one runtime since the node last drained them."""

    def __init__(self) -> None:
        self._events: list[LogEvent] = []
        self._throttles: dict[tuple[object, str], _Throttle] = {}

    def add(self, level: str, text: str) -> None:
        """Append an event."""
        self._events.append(LogEvent(level, text))

    def add_event(self, event: LogEvent) -> None:
        """Append a prepared event (a message that is always the same)."""
        self._events.append(event)

    def throttled(self, level: str, key: tuple[object, str], now_ns: int, text: str) -> None:
        """Append an event unless one of ``key`` went out less than
        :data:`LOG_THROTTLE_INTERVAL` before ``now_ns`` (then count it as left out).

        Parameters
        ----------
        level : str
            As :attr:`LogEvent.level`.
        key : tuple
            What recurs (e.g. the input and the kind of problem).
        now_ns : int
            Node-clock time in ns.
        text : str
            The message; the next one let through says how many were left out.
        """
        throttle = self._throttles.setdefault(key, _Throttle())
        if throttle.last_ns is not None and now_ns - throttle.last_ns < _THROTTLE_NS:
            throttle.suppressed += 1
            return
        if throttle.suppressed:
            kind = 'error' if level == 'error' else 'warning'
            text += f' ({throttle.suppressed} more since the last such {kind})'
        self._events.append(LogEvent(level, text))
        throttle.last_ns, throttle.suppressed = now_ns, 0

    def forget(self, key: tuple[object, str]) -> None:
        """Let the next message of ``key`` through at once."""
        self._throttles.pop(key, None)

    def shift(self, jump_ns: int) -> None:
        """Move the throttles' times by a jump of the node clock."""
        for throttle in self._throttles.values():
            if throttle.last_ns is not None:
                throttle.last_ns += jump_ns

    def drain(self) -> list[LogEvent]:
        """Return and forget the events since the last call."""
        events, self._events = self._events, []
        return events
