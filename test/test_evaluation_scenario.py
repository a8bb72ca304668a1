"""Scenarios: events in time order."""

import pytest

from airmotor_sim.evaluation.scenario import Event, Scenario


def test_scenario_events_must_be_ordered() -> None:
    with pytest.raises(ValueError, match='time order'):
        Scenario(1.0, (Event(0.5, setpoint=1.0), Event(0.2, setpoint=2.0)))
