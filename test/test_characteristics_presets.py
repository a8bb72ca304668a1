"""The shipped presets (issue 28 item 6): config/motor_small.yaml, motor_medium.yaml and
motor_large.yaml, each calibrated from its datasheet in config/datasheets/, read as
motor_node reads a params file, reproducing its sheet's figures, and changing with the
supply pressure as Atlas Copco's correction table says (item 3: within 0.1 of every
factor from 3 to 7 bar gauge)."""

from __future__ import annotations

import pytest

from airmotor_sim.characteristics import catalogue
from airmotor_sim.characteristics.calibrate import TOLERANCE, plausibility
from airmotor_sim.characteristics.datasheet import FIGURES, read_datasheet
from airmotor_sim.characteristics.measure import measure_characteristics
from airmotor_sim.config_schema import read_params_file
from airmotor_sim.driver.motor_parameters import MotorNodeParameters
from airmotor_sim.harness.processes import shipped_config

PRESETS = [('motor_small.yaml', 'small_0.2kW.yaml'),
           ('motor_medium.yaml', 'medium_0.5kW.yaml'),
           ('motor_large.yaml', 'large_3.5kW.yaml')]
#: The table's pressures, bar gauge.
GAUGES = sorted(catalogue.ATLAS_COPCO)


@pytest.mark.parametrize('preset, sheet_name', PRESETS)
def test_preset_reproduces_its_sheet_and_the_catalogue_at_every_pressure(
        preset: str, sheet_name: str) -> None:
    path = shipped_config(preset)
    text = path.read_text()
    # It says what it was built from, and motor_node's parameter path takes it.
    assert f'config/datasheets/{sheet_name}' in text.split('/**:')[0]
    params = MotorNodeParameters.from_mapping(read_params_file(path)).params
    sheet = read_datasheet(shipped_config(f'datasheets/{sheet_name}'), params)
    assert params.supply_pressure == pytest.approx(sheet.supply_pressure)
    pressures = [params.supply_pressure,
                 *(params.exhaust_pressure + g * 1e5 for g in GAUGES)]
    summaries = [c.summary for c in measure_characteristics(params, pressures)]
    rated = summaries[0]
    for name, value in sheet.figures.items():
        assert getattr(rated, FIGURES[name][1]) == pytest.approx(value, rel=TOLERANCE), name
    assert all(check.ok for check in plausibility(params, rated)), \
        [str(c) for c in plausibility(params, rated) if not c.ok]
    for gauge, factors in zip(GAUGES, catalogue.pressure_factors(rated, summaries[1:])):
        for kind in catalogue.KINDS:
            published = catalogue.correction_factor(kind, gauge)
            assert factors[kind] == pytest.approx(published, abs=0.1), (gauge, kind)
