"""Shared fixtures: DDS isolation for tests that start ROS 2 participants, and an executor."""

from __future__ import annotations

import itertools
import os
from typing import Iterator

import pytest

_counter = itertools.count()
# Domain ids 1..200 leave room for Fast DDS port arithmetic (max 232); the PID spreads
# concurrent pytest runs over the range, the counter separates tests within one run.
_DOMAIN_SPAN = 200


@pytest.fixture
def ros_domain_id(monkeypatch: pytest.MonkeyPatch) -> int:
    """Give the test its own ROS_DOMAIN_ID, localhost-only discovery, in os.environ.

    Subprocesses started by the test inherit both variables.
    """
    domain = 1 + (os.getpid() * 37 + next(_counter)) % _DOMAIN_SPAN
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    monkeypatch.delenv('ROS_LOCALHOST_ONLY', raising=False)
    return domain


@pytest.fixture
def ros_context(ros_domain_id: int) -> Iterator[object]:
    """An initialised rclpy Context of its own on the test's domain, shut down afterwards."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    try:
        yield context
    finally:
        if context.ok():
            rclpy.shutdown(context=context)


@pytest.fixture
def executor(ros_context) -> Iterator[object]:
    """A SingleThreadedExecutor on the test's context, shut down afterwards."""
    from rclpy.executors import SingleThreadedExecutor

    executor = SingleThreadedExecutor(context=ros_context)
    yield executor
    executor.shutdown()


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Mark every test that starts DDS participants or node processes ``ros``.

    They are the tests that take ``ros_domain_id`` (directly, or through ``ros_context``
    and ``executor``): a test that starts ROS 2 must isolate itself, so the fixture
    finds them all. ``make test-fast`` deselects them with ``-m 'not ros'``.

    They are also one ``xdist_group``: under ``pytest -n 2 --dist loadgroup`` (``make
    test``) they run one after the other in one worker, as their timing assumes (a node
    process and its peers take about a core), while the other worker runs the rest.
    """
    for item in items:
        if 'ros_domain_id' in getattr(item, 'fixturenames', ()):
            item.add_marker(pytest.mark.ros)
            item.add_marker(pytest.mark.xdist_group('ros'))
