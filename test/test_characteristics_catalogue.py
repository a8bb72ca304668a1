"""The published correction factors of catalogue motors for other supply pressures
(issue 28 item 3), as the calibration and the presets' tests use them."""

from __future__ import annotations

import pytest

from airmotor_sim.characteristics import catalogue


def test_correction_table_is_the_published_one_relative_to_any_rated_pressure() -> None:
    # Atlas Copco's table at its own rated 6.3 bar gauge.
    assert catalogue.correction_factor('power', 4.0) == 0.51
    assert catalogue.correction_factor('speed', 3.0) == 0.73
    assert catalogue.correction_factor('speed', 6.3) == 1.0
    # Relative to 6 bar: Parker's one stated value, power at 4 bar 0.55 of that at 6.
    parker = catalogue.correction_factor('power', 4.0, 6.0)
    assert parker == pytest.approx(catalogue.PARKER_POWER[2], abs=0.02)
    assert catalogue.correction_factor('torque', 6.5) == pytest.approx(
        1.0 + 0.2 / 0.7 * 0.09)
    with pytest.raises(ValueError, match='outside the correction table'):
        catalogue.correction_factor('power', 2.0)
    assert not catalogue.in_range(8.0) and catalogue.in_range(3.0)
