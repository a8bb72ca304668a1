"""The table writers: the compiled CSV writer of numeric arrays against Python's formatting
and against the csv module's writer, whose files it replaces for a run's samples."""

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from airmotor_sim.offline import tables
from airmotor_sim.offline.simulate import CSV_COLUMNS, simulate, write_csv
from airmotor_sim.offline.tables import write_array_csv, write_table_csv
from airmotor_sim.physics.model import ValveCommand
from airmotor_sim.physics.params import MotorParams


def written_values(path: Path) -> tuple[list[str], list[list[str]]]:
    with path.open(newline='') as stream:
        rows = list(csv.reader(stream))
    return rows[0], rows[1:]


def test_numbers_are_written_as_percent_15g_writes_them(tmp_path: Path) -> None:
    """Correctly rounded to 15 digits wherever the power of ten is exact (1e-8 up to
    1e37 here), and the special values as Python writes them."""
    rng = np.random.default_rng(29)
    values = np.concatenate([
        rng.uniform(1.0, 10.0, 3000) * 10.0 ** rng.integers(-8, 37, 3000)
        * rng.choice([-1.0, 1.0], 3000),
        [0.0, -0.0, 1.0, 0.5, 0.1, 0.001, 1e-4, 1e-5, 2.0 / 3.0, 100.0, 1e14, 1e15, 1e16,
         123456789012345.0, 999999999999999.5, 9.9999999999999995e14, 54.254372810000005,
         533912.1234567891, 1.5e-3, math.nan, math.inf, -math.inf]])
    path = write_array_csv(tmp_path / 'v.csv', ['v'], values.reshape(-1, 1))
    header, rows = written_values(path)
    assert header == ['v']
    assert [r[0] for r in rows] == ['%.15g' % v for v in values]


def test_numbers_beyond_the_exact_powers_are_within_one_unit_of_the_15th_digit(
        tmp_path: Path) -> None:
    values = np.array([1e-300, 5e-324, 2.2250738585072014e-308, 3.7e-25, -6.1e-20,
                       1.5e308, 4.2e200])
    _, rows = written_values(write_array_csv(tmp_path / 'v.csv', ['v'], values.reshape(-1, 1)))
    for value, (text,) in zip(values, rows):
        assert len(text.replace('-', '').replace('.', '').split('e')[0]) <= 15
        assert float(text) == pytest.approx(value, rel=1e-14, abs=1e-323)


def test_a_run_written_is_the_csv_module_file_within_the_15th_digit(tmp_path: Path) -> None:
    run = simulate(MotorParams(vanes=4), ValveCommand(0.002, -0.002), 0.2)
    write_csv(run, tmp_path / 'new.csv')
    data = np.column_stack([run[name] for name in CSV_COLUMNS])
    write_table_csv(tmp_path / 'old.csv', CSV_COLUMNS, data.tolist())
    new_header, new_rows = written_values(tmp_path / 'new.csv')
    old_header, old_rows = written_values(tmp_path / 'old.csv')
    assert new_header == old_header == list(CSV_COLUMNS)
    assert len(new_rows) == len(old_rows) == 201
    new, old = np.array(new_rows, dtype=float), np.array(old_rows, dtype=float)
    np.testing.assert_allclose(new, old, rtol=5e-15, atol=0.0)
    assert np.array_equal(old, data)                   # repr: every bit
    lines = (tmp_path / 'new.csv').read_bytes().split(b'\r\n')
    assert len(lines) == 203 and lines[-1] == b''      # CRLF, as the csv module writes


def test_chunks_join_into_the_one_file(tmp_path: Path, monkeypatch) -> None:
    data = np.random.default_rng(3).standard_normal((1000, 3)) * 1e4
    whole = write_array_csv(tmp_path / 'whole.csv', ['a', 'b', 'c'], data).read_bytes()
    monkeypatch.setattr(tables, 'CHUNK_ROWS', 7)
    assert write_array_csv(tmp_path / 'chunked.csv', ['a', 'b', 'c'], data).read_bytes() == whole
    empty = write_array_csv(tmp_path / 'sub' / 'empty.csv', ['a'], np.empty((0, 1)))
    assert empty.read_bytes() == b'a\r\n'


def test_an_array_that_is_not_the_header_s_columns_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r'shape \(4, 2\) under 3 column names'):
        write_array_csv(tmp_path / 'x.csv', ['a', 'b', 'c'], np.zeros((4, 2)))
    assert not (tmp_path / 'x.csv').exists()
