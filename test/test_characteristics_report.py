"""The report of a characteristic: ``python -m airmotor_sim characteristics`` writes
characteristics.csv, summary.csv and the figure, with the numbers of the API."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import pytest

from airmotor_sim.characteristics.measure import measure_characteristics
from airmotor_sim.characteristics.report import DATASHEET_COLUMNS, POINT_COLUMNS
from airmotor_sim.cli import load_params
from airmotor_sim.harness.processes import shipped_config

REALISTIC = str(shipped_config('motor_realistic.yaml'))


def test_characteristics_command_writes_tables_and_figure(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, '-m', 'airmotor_sim', 'characteristics', '--params', REALISTIC,
         '--supply-pressure', '400000,600000', '--points', '5', '--output', 'out'],
        cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    for text in ('free speed', 'supply pressure, gauge', 'air at standstill', '4 bar',
                 '6 bar', 'density 1.2043 kg/m^3'):
        assert text in proc.stdout
    with (tmp_path / 'out/characteristics.csv').open() as stream:
        rows = list(csv.DictReader(stream))
    with (tmp_path / 'out/summary.csv').open() as stream:
        summary = list(csv.DictReader(stream))
    assert list(rows[0]) == list(POINT_COLUMNS) and len(rows) == 10
    assert list(summary[0]) == list(DATASHEET_COLUMNS) and len(summary) == 2
    assert (tmp_path / 'out/characteristics.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    # The same numbers as the API.
    params = load_params(REALISTIC, [])
    curve = measure_characteristics(params, [600000.0], points=5)[0]
    for row, point in zip(rows[5:], curve.points):
        assert float(row['speed_rad_s']) == point.speed
        assert float(row['air_consumption_g_s']) == point.air_consumption * 1e3
        assert row['status'] == point.status
    assert float(summary[1]['max_power_w']) == curve.summary.max_power
    assert float(summary[1]['supply_pressure_bar_gauge']) == pytest.approx(4.98675)
