"""What the README says about the parameters, against the specs it describes."""

from __future__ import annotations

import re
from pathlib import Path

from airmotor_sim.ros.motor_node import ALL_SPECS

README = Path(__file__).resolve().parents[1] / 'README.md'


def test_the_readme_lists_exactly_the_read_only_parameters_of_motor_node() -> None:
    text = README.read_text()
    section = text[text.index('## motor_node'):text.index('### The loop and its timing')]
    paragraph = section[section.index('Read-only'):section.index('Everything else')]
    listed = set(re.findall(r'`(\w+)`', paragraph))
    assert listed == {name for name, spec in ALL_SPECS.items() if spec.read_only}
