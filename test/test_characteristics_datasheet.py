"""Datasheet files: a bad field, unit or value, or an unreadable file, is refused by
``python -m airmotor_sim calibrate`` with one error line naming it."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from airmotor_sim.cli import main
from airmotor_sim.harness.processes import shipped_config

REALISTIC = str(shipped_config('motor_realistic.yaml'))


@pytest.mark.parametrize('change, message', [
    ({'free_speed': None}, "the field 'free_speed' is missing"),
    ({'speed_at_max_power': None}, 'needs speed_at_max_power or stall_torque'),
    ({'free_speed': '1800'}, "'free_speed' = '1800': must be a number and a unit"),
    ({'free_speed': 1800}, "'free_speed' = 1800: must be a number and a unit"),
    ({'free_speed': '1800 furlongs'}, "unknown unit 'furlongs'"),
    ({'max_power': '400 rpm'}, "'max_power' = '400 rpm': unknown unit 'rpm'"),
    ({'free_speed': '-1800 rpm'}, "'free_speed' = '-1800 rpm': must be > 0"),
    ({'air_consumption_at_max_power': '0 l/s'}, 'must be > 0'),
    ({'supply_pressure': '6.3 bar'}, "'supply_pressure' = '6.3 bar': must say gauge or "
                                     'absolute'),
    ({'fre_speed': '1800 rpm'}, "'fre_speed': is not a known field (did you mean "
                                "'free_speed'?)"),
    ({'vanes': 2}, "'vanes' = 2: must be an integer >= 3"),
    ({'dimensions': {'bore': '70 mm'}}, "'dimensions.bore': is not a known dimension"),
    ({'dimensions': {'vane_length': '-4 mm'}}, "'dimensions.vane_length' = '-4 mm': must "
                                               'be > 0'),
    ({'other_pressures': {'supply_pressure': '4 bar gauge'}},
     "'other_pressures' = {'supply_pressure': '4 bar gauge'}: must be a list"),
    ({'other_pressures': ['4 bar gauge']}, "'other_pressures[0]' = '4 bar gauge': must be a "
                                           'mapping'),
    ({'other_pressures': [{'free_speed': '1500 rpm'}]},
     "'other_pressures[0].supply_pressure' is missing"),
    ({'other_pressures': [{'supply_pressure': '4 bar gauge', 'vanes': 8}]},
     "'other_pressures[0].vanes': is not a figure"),
    ({'other_pressures': [{'supply_pressure': '4 bar gauge'}]},
     "'other_pressures[0]': gives no figure"),
    ({'other_pressures': [{'supply_pressure': '4 bar', 'max_power': '200 W'}]},
     "'other_pressures[0].supply_pressure' = '4 bar': must say gauge or absolute"),
    ({'other_pressures': [{'supply_pressure': '4 bar gauge', 'max_power': '200 rpm'}]},
     "'other_pressures[0].max_power' = '200 rpm': unknown unit 'rpm'"),
    ({'other_pressures': [{'supply_pressure': '731.325 kPa absolute', 'max_power': '200 W'}]},
     "'other_pressures[0].supply_pressure' = '731.325 kPa absolute': a pressure given twice"),
])
def test_bad_datasheet_is_one_error_line(tmp_path: Path, capsys, change: dict,
                                         message: str) -> None:
    fields = {'supply_pressure': '6.3 bar gauge', 'free_speed': '1800 rpm',
              'max_power': '400 W', 'speed_at_max_power': '900 rpm',
              'air_consumption_at_max_power': '9.5 l/s'}
    fields.update(change)
    (tmp_path / 'sheet.yaml').write_text(
        yaml.safe_dump({k: v for k, v in fields.items() if v is not None}))
    assert main(['calibrate', str(tmp_path / 'sheet.yaml'), '--output',
                 str(tmp_path / 'm.yaml'), '--base', REALISTIC]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('error: ') and message in err[0], err


@pytest.mark.parametrize('text, message', [
    (None, 'cannot be read'),
    ('free_speed: [1800\n', 'is not valid YAML at line'),
    ('- 1800 rpm\n', 'must be a mapping of fields'),
])
def test_unreadable_datasheet_is_one_error_line(tmp_path: Path, capsys, text, message) -> None:
    path = tmp_path / 'sheet.yaml'
    if text is not None:
        path.write_text(text)
    assert main(['calibrate', str(path), '--output', str(tmp_path / 'm.yaml'), '--base',
                 REALISTIC]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
