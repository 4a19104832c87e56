"""Reading the study database into one pandas DataFrame per table (read-only).

`load_tables(url)` is the single entry point the report uses. It reads through
`db.export.read_tables` (which opens only an existing, migrated database) and makes sure every
table of the schema is present with every column the analysis may touch.
"""

from __future__ import annotations

import pandas as pd

from db import models


def _complete(tables: dict[str, pd.DataFrame]) -> dict[str, pd.DataFrame]:
    """Every schema table present with every schema column (missing ones, e.g. secrets the
    export leaves out, as empty columns)."""
    out = {}
    for table in models.Base.metadata.sorted_tables:
        df = tables.get(table.name)
        df = pd.DataFrame() if df is None else df.reset_index(drop=True)
        for column in table.columns:
            if column.name not in df.columns:
                df[column.name] = pd.Series([None] * len(df), dtype=object)
        out[table.name] = df
    return out


def load_tables(url: str) -> dict[str, pd.DataFrame]:
    """Every table of the study database at `url`; ValueError with a one-line reason on failure."""
    from db.export import read_tables

    try:
        tables = read_tables(url)
    except ValueError:
        raise
    except Exception as exc:  # noqa: BLE001 - driver errors become one clear line
        raise ValueError(f"cannot read the database {redact_url(url)}: {exc}") from exc
    return _complete(tables)


def redact_url(url: str) -> str:
    """`url` with any password replaced by ***, for printing in the report."""
    try:
        from db.session import describe_url

        return describe_url(url)
    except Exception:  # noqa: BLE001 - an unparsable URL is shown as given, minus credentials
        return url.split("@")[-1] if "@" in url else url
