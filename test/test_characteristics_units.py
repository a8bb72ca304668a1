"""Units of catalogues: normal litres at the ANR reference atmosphere."""

from __future__ import annotations

import pytest

from airmotor_sim.characteristics.units import normal_litres_per_minute


def test_normal_litres_at_the_anr_atmosphere() -> None:
    # ANR 20 C, 1.01325 bar: 1.2043 kg/m^3 for air.
    assert normal_litres_per_minute(1.2043e-3 / 60.0, 287.0) == pytest.approx(1.0, rel=1e-4)
