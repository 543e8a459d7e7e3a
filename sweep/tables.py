"""Reading and writing tables (CSV or parquet by extension), atomically."""

from __future__ import annotations

import os
from pathlib import Path

import pandas as pd

__all__ = ["read_table", "write_table", "TableError"]


class TableError(ValueError):
    """A table that cannot be read or written (message fit for a one-line CLI error)."""


def _kind(path: Path) -> str:
    ext = path.suffix.lower()
    if ext in (".csv", ".txt"):
        return "csv"
    if ext in (".parquet", ".pq"):
        return "parquet"
    raise TableError(f"{path}: unknown table extension {ext!r} (use .csv or .parquet)")


def read_table(path: str | Path) -> pd.DataFrame:
    """Read a CSV or parquet table."""
    path = Path(path)
    kind = _kind(path)
    if not path.is_file():
        raise TableError(f"{path}: no such file")
    try:
        return pd.read_csv(path) if kind == "csv" else pd.read_parquet(path)
    except Exception as exc:  # pandas/pyarrow raise many types for malformed files
        raise TableError(f"{path}: cannot read {kind}: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}") from exc


def write_table(df: pd.DataFrame, path: str | Path) -> None:
    """Write a CSV or parquet table atomically (temp file in the same folder, then rename)."""
    path = Path(path)
    kind = _kind(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    if kind == "csv":
        df.to_csv(tmp, index=False)
    else:
        df.to_parquet(tmp, index=False)
    os.replace(tmp, path)
