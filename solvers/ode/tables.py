"""Tables of named columns with units, written as CSV or Parquet and read by pandas: the one writer
of the project's tables (a study's, a basin stability's)."""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["ColumnTable", "Table"]


class ColumnTable:
    """What a table of columns writes: a subclass holds ``columns`` (name to ndarray, all one length) and
    ``units`` (name to unit, ``""`` for none)."""

    columns: dict
    units: dict

    def __len__(self) -> int:
        return len(next(iter(self.columns.values()), ()))

    def header(self) -> list[str]:
        """Column names with units, ``"cct [ms]"``, as the CSV writes them."""
        return [f"{k} [{self.units[k]}]" if self.units.get(k) else k for k in self.columns]

    def to_csv(self, path) -> Path:
        """Write the table as CSV (pandas: ``read_csv``; polars: ``read_csv``); returns the path.

        A NaN (no value: no CCT, a point without an equilibrium) is an empty cell, an infinite
        value (a ``ride_through_margin`` beyond ``max_scale``) is ``inf``, a float column's whole numbers
        ``902.0`` (so that it reads back as floats), a boolean ``True``/``False``.
        """
        p = Path(path)
        with p.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(self.header())
            for i in range(len(self)):
                w.writerow([_cell(self.columns[k][i]) for k in self.columns])
        return p

    def to_parquet(self, path) -> Path:
        """Write the table as Parquet, columns named as in the CSV (needs pyarrow: ``pip install wpp-roa[parquet]``).

        Raises
        ------
        ImportError
            Where pyarrow is not installed (the message says how to install it).
        """
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            raise ImportError("writing Parquet needs pyarrow: pip install pyarrow (or wpp-roa[parquet])") from None
        cols = {h: (_objects(self.columns[k]) if self.columns[k].dtype == object else self.columns[k])
                for h, k in zip(self.header(), self.columns)}
        p = Path(path)
        pq.write_table(pa.table(cols), p)
        return p

    def to_pandas(self):
        """The table as a pandas DataFrame (pandas is not a dependency of the project: install it to use this)."""
        import pandas as pd

        return pd.DataFrame({h: self.columns[k] for h, k in zip(self.header(), self.columns)})


@dataclass
class Table(ColumnTable):
    """A plain table: ``columns`` (name to ndarray) and their ``units``."""

    columns: dict
    units: dict = field(default_factory=dict)


def _objects(col) -> list:
    """An object column for Parquet: booleans with gaps stay booleans (nulls), anything else text."""
    vals = list(col)
    if all(x is None or isinstance(x, (bool, np.bool_)) for x in vals):
        return [None if x is None else bool(x) for x in vals]
    return [None if x is None else str(x) for x in vals]


def _cell(x):
    """A CSV cell: NaN (no value) empty, an infinite number ``inf`` or ``-inf``, a whole float ``902.0`` (a float
    column reads back as floats, as pandas and polars infer them, whatever its values)."""
    if isinstance(x, (float, np.floating)):
        if np.isnan(x):
            return ""
        text = format(float(x), ".12g")  # 'inf', '-inf', '1e+20'
        return text + ".0" if text.lstrip("-").isdigit() else text
    return x.item() if isinstance(x, np.generic) else x
