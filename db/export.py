"""Tables as pandas DataFrames and as long-format CSV files with a data dictionary.

Every table is already long: one row per observation (an attempt, an outcome of an attempt in one
task, one questionnaire item answered, ...). Column dtypes: integers `Int64`, floats `float64`,
booleans `boolean`, text `string`, timestamps `datetime64[us, UTC]`, JSON columns Python objects.
In the CSV files an empty cell is a missing value, booleans are `true`/`false`, timestamps ISO 8601
with offset, JSON columns JSON text. `load_csv_export` reads such a folder back to the same frames.
Session tokens (secrets) are never exported (`db.dictionary.NOT_EXPORTED`). The files are study
data like the database: written 0600 (owner only, whatever the umask), a new export folder 0700.

Spreadsheet formulas are neutralised: a text cell that begins with `=`, `+`, `-`, `@`, a tab or a
carriage return (what Excel, LibreOffice and Google Sheets read as the start of a formula) is
written with one extra leading `'`, and so is a text cell that already begins with `'` (so the
escape can be undone exactly). `load_csv_export` removes that one `'` again. JSON columns are not
touched (a JSON value starts with `{`, `[`, `"`, a digit or `-` followed by a digit).
"""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pandas as pd
from sqlalchemy import JSON, Boolean, Engine, Float, Integer, String, Table, func, inspect, select
from sqlalchemy.engine import URL

from db.dictionary import NOT_EXPORTED, describe
from db.models import Base, UTCDateTime
from db.session import open_existing

DICTIONARY_FILE = "data_dictionary.csv"
# first characters a spreadsheet takes as the start of a formula (OWASP "CSV injection")
FORMULA_PREFIXES = ("=", "+", "-", "@", "\t", "\r")
TEXT_ESCAPE = "'"
DICTIONARY_COLUMNS = ["table", "column", "type", "nullable", "description"]
_TIME_DTYPE = "datetime64[us, UTC]"


def column_kind(column: Any) -> str:
    """The data-dictionary type of a column: integer, float, boolean, datetime, json or text."""
    kinds = ((UTCDateTime, "datetime"), (JSON, "json"), (Boolean, "boolean"),
             (Float, "float"), (Integer, "integer"), (String, "text"))
    for cls, kind in kinds:
        if isinstance(column.type, cls):
            return kind
    raise TypeError(f"no export type for {column.table.name}.{column.name} ({column.type})")


def exported_columns(table: Table) -> list[Any]:
    """The columns of `table` that are exported (all but secrets)."""
    return [c for c in table.columns if (table.name, c.name) not in NOT_EXPORTED]


def _to_series(values: list[Any], kind: str) -> pd.Series:
    if kind == "integer":
        return pd.Series(pd.array(values, dtype="Int64"))
    if kind == "float":
        return pd.Series([math.nan if x is None else x for x in values], dtype="float64")
    if kind == "boolean":
        return pd.Series(pd.array(values, dtype="boolean"))
    if kind == "text":
        return pd.Series(pd.array(values, dtype=pd.StringDtype()))
    if kind == "datetime":
        return pd.Series(pd.to_datetime(pd.Series(values, dtype=object), utc=True)).astype(_TIME_DTYPE)
    return pd.Series(values, dtype=object)


def _engine(url_or_engine: str | URL | Engine) -> tuple[Engine, bool]:
    if isinstance(url_or_engine, Engine):
        return url_or_engine, False
    return open_existing(url_or_engine), True


def read_tables(url_or_engine: str | URL | Engine) -> dict[str, pd.DataFrame]:
    """Every table as a DataFrame (rows ordered by primary key), keyed by table name. A table a
    later migration added (e.g. `analysis_plans`, 0006) that an older database lacks is read as
    empty, so a database made before it still exports and reports (`db init` migrates it)."""
    engine, owned = _engine(url_or_engine)
    frames: dict[str, pd.DataFrame] = {}
    try:
        with engine.connect() as conn:
            present = set(inspect(conn).get_table_names())
            for table in Base.metadata.sorted_tables:
                cols = exported_columns(table)
                rows = (conn.execute(select(*cols).order_by(*table.primary_key.columns)).all()
                        if table.name in present else [])
                frames[table.name] = pd.DataFrame(
                    {c.name: _to_series([r[i] for r in rows], column_kind(c))
                     for i, c in enumerate(cols)}
                )
    finally:
        if owned:
            engine.dispose()
    return frames


def row_counts(engine: Engine) -> dict[str, int]:
    """The number of rows of every study table (`pecan-study db info`), in dependency order."""
    with engine.connect() as conn:
        return {t.name: int(conn.execute(select(func.count()).select_from(t)).scalar_one())
                for t in Base.metadata.sorted_tables}


def neutralise_formula(text: str) -> str:
    """`text` as a CSV text cell: one `'` prepended when it starts like a formula (`=`, `+`, `-`,
    `@`, tab, CR) or with `'` itself; any other text unchanged. Inverse: `restore_text`."""
    if text.startswith(FORMULA_PREFIXES + (TEXT_ESCAPE,)):
        return TEXT_ESCAPE + text
    return text


def restore_text(cell: str) -> str:
    """The text a cell written by `neutralise_formula` came from (one leading `'` removed)."""
    return cell[1:] if cell.startswith(TEXT_ESCAPE) else cell


def _formatter(kind: str) -> Callable[[Any], str]:
    def fmt(x: Any) -> str:
        if x is None or x is pd.NA or (not isinstance(x, (list, dict)) and pd.isna(x)):
            return ""
        if kind == "boolean":
            return "true" if x else "false"
        if kind == "float":
            return repr(float(x))
        if kind == "datetime":
            return x.isoformat()
        if kind == "json":
            return json.dumps(x, sort_keys=True)
        return neutralise_formula(str(x))

    return fmt


def data_dictionary() -> pd.DataFrame:
    """One row per exported column: table, column, type, nullable, description."""
    rows = [
        (table.name, c.name, column_kind(c), bool(c.nullable), describe(table.name, c.name))
        for table in Base.metadata.sorted_tables
        for c in exported_columns(table)
    ]
    return pd.DataFrame(rows, columns=DICTIONARY_COLUMNS)


# how each table's rows belong to a study: (column, the table whose ids it holds)
_STUDY_KEYS = {
    "studies": ("id", None), "study_links": ("study_id", None), "sessions": ("study_id", None),
    "participants": ("id", "sessions.participant_id"), "blocks": ("session_id", "sessions.id"),
    "targets": ("block_id", "blocks.id"), "attempts": ("target_id", "targets.id"),
    "attempt_outcomes": ("attempt_id", "attempts.id"),
    "analysis_plans": ("study_id", None), "plan_amendments": ("study_id", None),
}


def study_tables(frames: dict[str, pd.DataFrame], study_id: str) -> dict[str, pd.DataFrame]:
    """The rows of `frames` (from `read_tables`) that belong to one study: its study row and link,
    its sessions, their participants, blocks, targets, attempts, outcomes, answers and events.
    Rows outside any session (console events) are left out; so is every row of a table that
    cannot be traced to a session. ValueError if the study is not in the database."""
    if study_id not in set(frames["studies"]["id"].astype(str)):
        known = ", ".join(sorted(frames["studies"]["id"].astype(str))) or "(none)"
        raise ValueError(f"unknown study {study_id!r}; studies in the database: {known}")
    out: dict[str, pd.DataFrame] = {}

    def ids(ref: str) -> set:
        table, column = ref.split(".")
        return set(out[table][column].dropna())

    for name in ("studies", "study_links", "analysis_plans", "plan_amendments", "sessions",
                 "participants", "blocks", "targets", "attempts", "attempt_outcomes"):
        if name not in frames:
            continue
        column, ref = _STUDY_KEYS[name]
        frame = frames[name]
        keep = frame[column].astype("string") == study_id if ref is None else frame[column].isin(ids(ref))
        out[name] = frame[keep.fillna(False).astype(bool)].reset_index(drop=True)
    sessions = ids("sessions.id")
    for name, frame in frames.items():
        if name in out:
            continue
        keep = frame["session_id"].isin(sessions) if "session_id" in frame else pd.Series(False, index=frame.index)
        out[name] = frame[keep.fillna(False).astype(bool)].reset_index(drop=True)
    return {name: out[name] for name in frames}


EXPORT_FILE_MODE = 0o600  # as the database file (db.session.DB_FILE_MODE)
EXPORT_DIR_MODE = 0o700


def make_export_dir(out: Path) -> None:
    """Create `out` (0700 for folders this call makes; an existing folder is left as it is).
    ValueError when it cannot be made."""
    try:
        out.mkdir(mode=EXPORT_DIR_MODE, parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"cannot create export folder {out}: {exc.strerror or exc}") from None


def open_private(path: Path):  # noqa: ANN201 - a text file object
    """`path` opened for writing (truncated) as a text file readable by its owner only (0600,
    also when it existed with wider permissions)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, EXPORT_FILE_MODE)
    try:
        os.fchmod(fd, EXPORT_FILE_MODE)
    except OSError:
        pass  # a file of another owner, or a file system without modes: written as it is
    return os.fdopen(fd, "w", newline="", encoding="utf-8")


def export_csv(url: str | URL | Engine, out_dir: str | Path, study: str | None = None) -> list[Path]:
    """Write `<table>.csv` for every table plus `data_dictionary.csv` into `out_dir`; returns the
    paths. With `study`, only that study's rows (`study_tables`)."""
    frames = read_tables(url)
    if study is not None:
        frames = study_tables(frames, study)
    dictionary = data_dictionary()
    out = Path(out_dir)
    make_export_dir(out)
    paths = []
    kinds = {(t, c): k for t, c, k in zip(dictionary["table"], dictionary["column"], dictionary["type"])}
    for name, frame in frames.items():
        path = out / f"{name}.csv"
        with open_private(path) as fh:
            writer = csv.writer(fh)
            writer.writerow(frame.columns)
            fmts = [_formatter(kinds[(name, c)]) for c in frame.columns]
            for row in frame.itertuples(index=False, name=None):
                writer.writerow([f(x) for f, x in zip(fmts, row)])
        paths.append(path)
    dict_path = out / DICTIONARY_FILE
    with open_private(dict_path) as fh:
        dictionary.assign(nullable=dictionary["nullable"].map({True: "true", False: "false"})).to_csv(
            fh, index=False
        )
    return paths + [dict_path]


def _parse(value: str, kind: str) -> Any:
    if kind == "integer":
        return int(value)
    if kind == "float":
        return float(value)
    if kind == "boolean":
        if value not in ("true", "false"):
            raise ValueError(f"expected true/false, got {value!r}")
        return value == "true"
    if kind == "datetime":
        return pd.Timestamp(value)
    if kind == "json":
        return json.loads(value)
    return restore_text(value)


def load_csv_export(out_dir: str | Path) -> dict[str, pd.DataFrame]:
    """Read a folder written by `export_csv` back into DataFrames with the dtypes of `read_tables`."""
    folder = Path(out_dir)
    dict_path = folder / DICTIONARY_FILE
    if not dict_path.is_file():
        raise ValueError(f"{folder} has no {DICTIONARY_FILE}; is it a pecan-study export?")
    dictionary = pd.read_csv(dict_path, dtype=str, keep_default_na=False)
    frames: dict[str, pd.DataFrame] = {}
    for table, cols in dictionary.groupby("table", sort=False):
        with (folder / f"{table}.csv").open(newline="", encoding="utf-8") as fh:
            reader = csv.reader(fh)
            header = next(reader)
            rows = list(reader)
        if header != list(cols["column"]):
            raise ValueError(f"{table}.csv columns {header} do not match the data dictionary")
        frames[table] = pd.DataFrame(
            {
                name: _to_series(
                    [None if r[i] == "" else _parse(r[i], kind) for r in rows], kind
                )
                for i, (name, kind) in enumerate(zip(cols["column"], cols["type"]))
            }
        )
    return frames
