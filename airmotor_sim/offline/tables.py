"""Tables: the one CSV writer of every table the package and its benchmarks write, and
the one printer of a table as aligned text."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any, Iterable, Sequence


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
