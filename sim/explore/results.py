"""``results.csv`` of an exploration, one row per variant, written as each finishes (9.3).

The header is written before the first variant runs and every row is flushed to disk when
its variant finishes, so an interrupted run keeps the rows it finished. :func:`read_rows`
reads the file back (``aer explore choose``, the gallery).
"""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path
from typing import IO, Any

from aer_robot.errors import InputError, SourceLocation
from aer_robot.sim.explore.worker import METRICS

RESULTS: str = "results.csv"


def columns(n_vary: int) -> list[str]:
    """The columns of results.csv for an exploration with ``n_vary`` ``--vary`` lines."""
    return ["variant", "sketch", "edits", "vary", *[f"vary{i + 1}" for i in range(n_vary)],
            "status", "validated", "worst_check", "worst_detail", *METRICS, "plan_hash",
            "error", "folder"]


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return "" if not math.isfinite(value) else f"{value:.6g}"
    return str(value)


class ResultsWriter:
    """Appends rows to ``results.csv`` and makes each durable before returning."""

    def __init__(self, path: Path, n_vary: int) -> None:
        self.path = path
        self.columns = columns(n_vary)
        self._file: IO[str] = path.open("w", encoding="utf-8", newline="")
        self._csv = csv.DictWriter(self._file, fieldnames=self.columns, extrasaction="ignore")
        self._csv.writeheader()
        self._sync()
        self.rows: list[dict[str, str]] = []

    def add(self, row: dict[str, Any]) -> dict[str, str]:
        cells = {k: _cell(row.get(k)) for k in self.columns}
        self._csv.writerow(cells)
        self._sync()
        self.rows.append(cells)
        return cells

    def _sync(self) -> None:
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        self._file.close()


def read_rows(folder: Path) -> list[dict[str, str]]:
    """The rows of ``FOLDER/results.csv`` (exit 2 naming the file if it is not one)."""
    path = Path(folder) / RESULTS
    if not path.is_file():
        raise InputError(SourceLocation(str(path)), "no such file",
                         "the --out folder of an 'aer explore' run (it holds results.csv)")
    with path.open(encoding="utf-8", newline="") as f:
        reader = csv.DictReader(f)
        if reader.fieldnames is None or "variant" not in reader.fieldnames:
            raise InputError(SourceLocation(str(path), 1), "no 'variant' column",
                             "the results.csv of 'aer explore'")
        return list(reader)


__all__ = ["RESULTS", "ResultsWriter", "columns", "read_rows"]
