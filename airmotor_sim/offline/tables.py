"""Tables: the CSV writers of every table the package and its benchmarks write, and the
one printer of a table as aligned text.

Two writers, for two kinds of table: :func:`write_table_csv` takes rows of any values
(names, numbers, strings) through the csv module; :func:`write_array_csv` takes a
numeric array, a run's samples, and formats it in one compiled call. Python's csv
module formats each float with ``repr``, about 1.5 us a value here, so that a run of
12 columns sampled every 1 ms cost 18 ms per simulated second to write, ten times its
integration (docs/performance.md); the compiled formatter writes the same numbers to
15 significant digits (``%.15g``, within one unit of the 15th digit), some 40 times
faster, in chunks of :data:`CHUNK_ROWS` rows so that its buffer does not grow with
the run.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from airmotor_sim.physics.jit import kernel

#: Significant digits of :func:`write_array_csv`: as many as a double's arithmetic
#: scales and rounds exactly enough to be right to the last one but at ties (a
#: double holds 15.95 decimal digits).
DIGITS = 15
#: Rows formatted per compiled call (and bytes of the buffer: 24 per value).
CHUNK_ROWS = 8192
#: Exact powers of ten, 1e0 ... 1e22 (the largest a double holds exactly).
_POWERS = np.array([10.0 ** k for k in range(23)])
_LOW, _HIGH = 10 ** (DIGITS - 1), 10 ** DIGITS
_TEN, _HUNDRED = np.uint64(10), np.uint64(100)
#: Trailing zeros stripped 8, 4, 2 and 1 at a time (at most DIGITS - 1 = 14 of them).
_STRIPS = ((np.uint64(10 ** 8), 8), (np.uint64(10 ** 4), 4), (np.uint64(100), 2),
           (np.uint64(10), 1))
_LOG10_2 = math.log10(2.0)
#: The characters of 00, 01, ..., 99, digits written two at a time.
_PAIRS = np.frombuffer(''.join(f'{i:02d}' for i in range(100)).encode(), dtype=np.uint8)
#: Bytes of the longest value: '-', '0.000', 15 digits; or '-d.', 14 digits, 'e-308'.
_VALUE_BYTES = 24
_MINUS, _DOT, _ZERO, _E, _PLUS, _COMMA, _CR, _LF = (ord(c) for c in '-.0e+,\r\n')


def write_table_csv(path: str | Path, header: Sequence[str],
                    rows: Iterable[Sequence[Any]]) -> Path:
    """Write rows under a header row as CSV, creating the file's directory.

    Parameters
    ----------
    path : str or Path
        Output file.
    header : sequence of str
        Column names.
    rows : iterable of sequences
        The rows, one value per column.

    Returns
    -------
    Path
        The file written.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open('w', newline='') as stream:
        writer = csv.writer(stream)
        writer.writerow(header)
        writer.writerows(rows)
    return path


def print_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> None:
    """Print rows of strings as an aligned table."""
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(header)]
    print('  '.join(h.rjust(w) for h, w in zip(header, widths)))
    for row in rows:
        print('  '.join(c.rjust(w) for c, w in zip(row, widths)))


@kernel
def _split(a: float) -> tuple[float, float]:
    """Return (high, low), a = high + low exactly, each of 26 bits (Veltkamp)."""
    t = 134217729.0 * a
    high = t - (t - a)
    return high, a - high


@kernel
def _product(a: float, b: float) -> tuple[float, float]:
    """Return (p, e): p = fl(a b) and a b = p + e exactly (Dekker)."""
    p = a * b
    a_high, a_low = _split(a)
    b_high, b_low = _split(b)
    return p, ((a_high * b_high - p) + a_high * b_low + a_low * b_high) + a_low * b_low


@kernel
def _decimal(value: float, shift: int) -> int:
    """Return value * 10**shift rounded to the nearest integer (value > 0).

    Exact for |shift| <= 22 (the power of ten is exact, and the rounding error of the
    product or quotient is carried along), within an ulp beyond.
    """
    while shift > 22:
        value *= _POWERS[22]
        shift -= 22
    while shift < -22:
        value /= _POWERS[22]
        shift += 22
    if shift >= 0:
        scaled, error = _product(value, _POWERS[shift])
    else:
        power = _POWERS[-shift]
        scaled = value / power
        back, back_error = _product(scaled, power)
        error = ((value - back) - back_error) / power
    number = int(math.floor(scaled))
    fraction = (scaled - number) + error
    if fraction > 0.5 or (fraction == 0.5 and number % 2 == 1):
        number += 1
    return number


@kernel
def _format_value(value: float, out: np.ndarray, at: int) -> int:
    """Write ``value`` as ``'%.15g' % value`` writes it at out[at:]; return the end."""
    if math.isnan(value):
        out[at], out[at + 1], out[at + 2] = 110, 97, 110                  # nan
        return at + 3
    if value < 0.0 or (value == 0.0 and math.copysign(1.0, value) < 0.0):
        out[at] = _MINUS
        at += 1
        value = -value
    if math.isinf(value):
        out[at], out[at + 1], out[at + 2] = 105, 110, 102                 # inf
        return at + 3
    if value == 0.0:
        out[at] = _ZERO
        return at + 1
    # The decimal exponent, and the value as an integer of DIGITS digits. The binary
    # exponent gives the decimal one or one less; rounding may carry into one more digit.
    exponent = int(math.floor((math.frexp(value)[1] - 1) * _LOG10_2))
    number = 0
    for _ in range(4):
        number = _decimal(value, DIGITS - 1 - exponent)
        if number >= _HIGH:
            exponent += 1
        elif number < _LOW:
            exponent -= 1
        else:
            break
    digits = np.uint64(number)
    significant = DIGITS
    for power, count in _STRIPS:                     # trailing zeros are not written
        if digits % power == 0:
            digits //= power
            significant -= count
    # Fixed notation where %g chooses it (0.000ddd, ddd.ddd, ddd000), else d.ddde+XX.
    fixed = -4 <= exponent < DIGITS
    first = at
    if fixed and exponent < 0:
        out[at], out[at + 1] = _ZERO, _DOT
        for i in range(-exponent - 1):
            out[at + 2 + i] = _ZERO
        first = at + 1 - exponent
    end = first + significant
    # The digits, two at a time from the last.
    position = end
    while digits >= _HUNDRED:
        rest = digits // _HUNDRED
        pair = 2 * (digits - rest * _HUNDRED)
        position -= 2
        out[position], out[position + 1] = _PAIRS[pair], _PAIRS[pair + 1]
        digits = rest
    if digits >= _TEN:
        position -= 2
        out[position], out[position + 1] = _PAIRS[2 * digits], _PAIRS[2 * digits + 1]
    else:
        out[position - 1] = _ZERO + digits
    # The point after digit ``point`` (the first in scientific notation), if a digit
    # follows it; integer zeros up to the point where none does.
    point = exponent if fixed else 0
    if fixed and exponent < 0:
        point = -1
    if 0 <= point < significant - 1:
        for i in range(end, first + point, -1):
            out[i] = out[i - 1]
        out[first + point + 1] = _DOT
        end += 1
    elif fixed and point >= significant:
        for i in range(end, first + point + 1):
            out[i] = _ZERO
        end = first + point + 1
    if fixed:
        return end
    out[end] = _E
    out[end + 1] = _MINUS if exponent < 0 else _PLUS
    end += 2
    exponent = abs(exponent)
    if exponent >= 100:
        out[end] = _ZERO + exponent // 100
        end += 1
    out[end], out[end + 1] = _ZERO + exponent // 10 % 10, _ZERO + exponent % 10
    return end + 2


@kernel
def _format_rows(data: np.ndarray, out: np.ndarray) -> int:
    """Write the rows of ``data`` as CSV lines (CRLF, as the csv module) into ``out``;
    return the bytes written. ``out`` holds _VALUE_BYTES per value and a line end."""
    at = 0
    for row in range(data.shape[0]):
        for column in range(data.shape[1]):
            if column:
                out[at] = _COMMA
                at += 1
            at = _format_value(data[row, column], out, at)
        out[at], out[at + 1] = _CR, _LF
        at += 2
    return at


def write_array_csv(path: str | Path, header: Sequence[str], data: np.ndarray) -> Path:
    """Write a numeric array under a header row as CSV, creating the file's directory.

    The file is the one :func:`write_table_csv` writes of ``data.tolist()`` but for the
    digits: each number to 15 significant digits, as ``'%.15g' % value`` (``repr``
    gives up to 17), formatted by a compiled kernel.

    Parameters
    ----------
    path : str or Path
        Output file.
    header : sequence of str
        Column names, one per column of ``data``.
    data : numpy.ndarray
        Shape (rows, len(header)), converted to float.

    Returns
    -------
    Path
        The file written.
    """
    data = np.asarray(data, dtype=float)
    if data.ndim != 2 or data.shape[1] != len(header):
        raise ValueError(f'an array of shape {data.shape} under {len(header)} column names')
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    chunk = min(CHUNK_ROWS, max(data.shape[0], 1))
    buffer = np.empty(chunk * (_VALUE_BYTES * data.shape[1] + 2), np.uint8)
    with path.open('w', newline='') as stream:
        csv.writer(stream).writerow(header)
        stream.flush()
        binary = stream.buffer
        for start in range(0, data.shape[0], chunk):
            written = _format_rows(np.ascontiguousarray(data[start:start + chunk]), buffer)
            binary.write(buffer[:written])
    return path
