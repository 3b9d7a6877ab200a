"""JSON Schemas and Arrow schemas, both derived from the records in :mod:`choreo.dataset.records`.

``python -m choreo.dataset.schema`` rewrites ``schemas/<table>.schema.json``; a test
checks that the committed files equal what this module derives, so they cannot
drift. Tables are checked against the JSON Schemas column-wise with pandas
(:func:`check_table`), which gives the same verdict as validating every row
with ``jsonschema`` (tested) at a speed that suits 300,000-row tables.
"""

from __future__ import annotations

import dataclasses
import json
import re
import sys
import types
import typing
import warnings
from datetime import datetime
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc

from choreo.dataset.findings import Finding
from choreo.dataset.records import ADDED_COLUMNS, PRIMARY_KEYS, TABLES, TIMESTAMP_PATTERN
from choreo.schemas import FORMAT_CHECKER

JSON_SCHEMA_DIALECT = "https://json-schema.org/draft/2020-12/schema"
SCHEMA_ID_BASE = "https://choreo-toolkit.org/schemas/"

# Column kinds: str, int, float, bool, datetime (a UTC timestamp, microseconds) and list (of strings).
_JSON_TYPES = {str: "string", int: "integer", float: "number", bool: "boolean", datetime: "string", list: "array"}
_JSON_EXTRA: dict[type, dict[str, Any]] = {datetime: {"format": "date-time"}, list: {"items": {"type": "string"}}}
TIMESTAMP_TYPE = pa.timestamp("us", tz="UTC")
_ARROW_TYPES: dict[type, pa.DataType] = {
    str: pa.string(),
    int: pa.int64(),
    float: pa.float64(),
    bool: pa.bool_(),
    datetime: TIMESTAMP_TYPE,
    list: pa.list_(pa.field("element", pa.string(), nullable=False)),
}  # Parquet names list items "element"
_PANDAS_TYPES = {
    str: pd.StringDtype(),
    int: pd.Int64Dtype(),
    float: pd.Float64Dtype(),
    bool: pd.BooleanDtype(),
    datetime: pd.DatetimeTZDtype(unit="us", tz="UTC"),
    list: np.dtype(object),
}
MAX_EXAMPLES = 5  # rows listed per schema finding; the rest are counted


@cache  # get_type_hints evaluates every string annotation of the record anew: a save asked for it ~60 times
def _field_type(record: type, name: str) -> tuple[type, bool]:
    """(column kind, nullable) of a record field from its annotation; ``list[str]`` is kind ``list``."""
    hint = typing.get_type_hints(record)[name]
    nullable = False
    if isinstance(hint, types.UnionType) or typing.get_origin(hint) is typing.Union:
        hint = [a for a in typing.get_args(hint) if a is not type(None)][0]
        nullable = True
    return (typing.get_origin(hint) or hint), nullable


@cache
def json_schema(table: str) -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of one row of ``table``."""
    record = TABLES[table]
    props: dict[str, Any] = {}
    for f in dataclasses.fields(record):
        base, nullable = _field_type(record, f.name)
        prop: dict[str, Any] = {"type": [_JSON_TYPES[base], "null"] if nullable else _JSON_TYPES[base]}
        prop.update(_JSON_EXTRA.get(base, {}))
        prop.update(f.metadata)
        if "enum" in prop and nullable:
            prop["enum"] = [*prop["enum"], None]
        props[f.name] = prop
    return {
        "$schema": JSON_SCHEMA_DIALECT,
        "$id": f"{SCHEMA_ID_BASE}{table}.schema.json",
        "title": table,
        "description": (record.__doc__ or "").strip(),
        "type": "object",
        "properties": props,
        "required": list(props),
        "additionalProperties": False,
        "x-primary-key": list(PRIMARY_KEYS[table]),
    }


@cache
def arrow_schema(table: str) -> pa.Schema:
    """The Arrow schema of ``table``'s Parquet file, derived from the same record."""
    record = TABLES[table]
    fields = []
    for f in dataclasses.fields(record):
        base, nullable = _field_type(record, f.name)
        fields.append(
            pa.field(f.name, _ARROW_TYPES[base], nullable=nullable, metadata={"description": f.metadata["description"]})
        )
    return pa.schema(fields, metadata={"table": table})


def pandas_dtypes(table: str) -> dict[str, Any]:
    record = TABLES[table]
    return {f.name: _PANDAS_TYPES[_field_type(record, f.name)[0]] for f in dataclasses.fields(record)}


def empty_frame(table: str) -> pd.DataFrame:
    return pd.DataFrame({c: pd.Series([], dtype=t) for c, t in pandas_dtypes(table).items()})


def frame_from_records(table: str, rows: list[Any]) -> pd.DataFrame:
    """A typed DataFrame from record instances or dicts."""
    if not rows:
        return empty_frame(table)
    dicts = [
        dataclasses.asdict(r) if dataclasses.is_dataclass(r) and not isinstance(r, type) else dict(r) for r in rows
    ]
    return coerce_frame(table, pd.DataFrame(dicts))


def coerce_frame(table: str, df: pd.DataFrame) -> pd.DataFrame:
    """Cast columns to the table's pandas dtypes (raises ValueError naming the column)."""
    out = {}
    for name, dtype in pandas_dtypes(table).items():
        if name not in df.columns and name in ADDED_COLUMNS.get(table, ()):  # a frame made before the column was
            out[name] = pd.Series([None] * len(df), dtype=dtype, index=df.index)
            continue
        if name not in df.columns:
            raise ValueError(f"table '{table}' lacks column '{name}'")
        try:
            if dtype == np.dtype(object):  # a list column: each cell a list of strings, or None
                out[name] = (
                    pd.Series([_as_list(v) for v in df[name]], dtype=object, index=df.index)
                    if len(df)
                    else pd.Series([], dtype=dtype)
                )
            else:
                out[name] = df[name].astype(dtype) if len(df) else pd.Series([], dtype=dtype)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"table '{table}' column '{name}' does not hold {dtype} values: {exc}") from None
    return pd.DataFrame(out)


def _as_list(v: Any) -> list[str] | None:
    if v is None or (isinstance(v, float) and np.isnan(v)) or v is pd.NA:
        return None
    if isinstance(v, str) or not isinstance(v, (list, tuple, np.ndarray)):
        raise TypeError(f"expected a list of strings, got {v!r}")
    return [str(x) for x in v]


def record_keys(table: str, df: pd.DataFrame, rows: np.ndarray | None = None) -> list[str]:
    """Human-readable key of each row (or of the given row positions)."""
    keys = [k for k in PRIMARY_KEYS[table] if k in df.columns]
    sub = df.iloc[rows] if rows is not None else df
    if not keys:
        return [f"row {i}" for i in (rows if rows is not None else range(len(df)))]
    parts = [sub[k].astype("string").fillna("<null>").to_numpy() for k in keys]
    return ["/".join(p) for p in zip(*parts)]


_KIND_NAMES = {datetime: "timestamp (UTC)", list: "list of strings"}


def _py_check(value: Any, base: type) -> bool:
    if base is datetime:  # text in the ISO form of files from earlier versions is a timestamp too
        return (isinstance(value, datetime) and value.tzinfo is not None) or (
            isinstance(value, str) and re.match(TIMESTAMP_PATTERN, value) is not None
        )
    if base is list:
        return isinstance(value, (list, tuple, np.ndarray)) and all(isinstance(x, str) for x in value)
    if base is str:
        return isinstance(value, str)
    if base is bool:
        return isinstance(value, (bool, np.bool_))
    if base is int:
        return (
            isinstance(value, (int, np.integer))
            and not isinstance(value, (bool, np.bool_))
            or (isinstance(value, (float, np.floating)) and float(value).is_integer())
        )
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def check_table(table: str, df: pd.DataFrame, source: str) -> list[Finding]:
    """Check a table against its JSON Schema, column by column.

    ``source`` names the file or operation for messages. Returns error findings
    (code ``schema.*``); an empty list means every row is valid.
    """
    schema = json_schema(table)
    props = schema["properties"]
    findings: list[Finding] = []

    def add(code: str, key: str, message: str, fix: str) -> None:
        findings.append(Finding("error", code, table, key, f"{source}: {message}", fix))

    missing = [c for c in props if c not in df.columns]
    extra = [c for c in df.columns if c not in props]
    if missing:
        add(
            "schema.column_missing",
            "*",
            f"columns {missing} are missing",
            f"write every column of schemas/{table}.schema.json",
        )
    if extra:
        add(
            "schema.column_unknown",
            "*",
            f"columns {extra} are not in the schema",
            "drop them or add them to dataset/records.py",
        )
    if missing:
        return findings

    def report(code: str, column: str, mask: np.ndarray, what: str, fix: str) -> None:
        rows = np.flatnonzero(mask)
        if rows.size == 0:
            return
        keys = record_keys(table, df, rows[:MAX_EXAMPLES])
        for r, k in zip(rows[:MAX_EXAMPLES], keys):
            add(code, k, f"column '{column}' {what}, got {df[column].iloc[r]!r}", fix)
        if rows.size > MAX_EXAMPLES:
            add(code, "*", f"column '{column}' {what} in {rows.size - MAX_EXAMPLES} more rows", fix)

    record = TABLES[table]
    for name, prop in props.items():
        s = df[name]
        jtypes = prop["type"] if isinstance(prop["type"], list) else [prop["type"]]
        base, nullable = _field_type(record, name)
        isna = s.isna().to_numpy(dtype=bool)
        if not nullable:
            report("schema.null", name, isna, "must not be empty", "fill in the value")
        present = ~isna
        if not present.any():
            continue
        if not _dtype_matches(s, base):
            ok = np.array([_py_check(v, base) if p else True for v, p in zip(s.to_numpy(dtype=object), present)])
            what = _KIND_NAMES.get(base, jtypes[0])
            report("schema.type", name, ~ok, f"must be of type {what}", f"write {what} values")
            if not ok.all():
                continue
            if base is datetime:  # text of the right form, from a file of an earlier version: also a real time?
                real = [
                    not isinstance(v, str) or FORMAT_CHECKER.conforms(v, "date-time") for v in s.to_numpy(dtype=object)
                ]
                report(
                    "schema.format",
                    name,
                    present & ~np.array(real, dtype=bool),
                    "must be a real UTC time (RFC 3339 date-time, e.g. 2024-05-01T12:00:00Z)",
                    "write the time in UTC, with a month of 1-12, a day that the month has and hours of 0-23",
                )
        if "enum" in prop:
            allowed = [v for v in prop["enum"] if v is not None]
            report(
                "schema.enum",
                name,
                present & ~s.isin(allowed).to_numpy(dtype=bool),
                f"must be one of {allowed}",
                "use one of the allowed values",
            )
        if base in (int, float):
            num = pd.to_numeric(s, errors="coerce").to_numpy(dtype=float, na_value=np.nan)
            if base is float:
                report(
                    "schema.type", name, present & ~np.isfinite(num), "must be a finite number", "write a finite number"
                )
            if "minimum" in prop:
                report(
                    "schema.minimum",
                    name,
                    present & (num < prop["minimum"]),
                    f"must be >= {prop['minimum']}",
                    "fix the value",
                )
            if "exclusiveMinimum" in prop:
                report(
                    "schema.minimum",
                    name,
                    present & (num <= prop["exclusiveMinimum"]),
                    f"must be > {prop['exclusiveMinimum']}",
                    "fix the value",
                )
        if base is str:
            st = s.astype("string")
            if "minLength" in prop:
                report(
                    "schema.min_length",
                    name,
                    present & (st.str.len().fillna(0).to_numpy() < prop["minLength"]),
                    f"must have at least {prop['minLength']} characters",
                    "fill in the value",
                )
            if "pattern" in prop:
                with warnings.catch_warnings():  # pandas warns about groups in the pattern; we only test matches
                    warnings.simplefilter("ignore", UserWarning)
                    ok = st.str.contains(prop["pattern"], regex=True).fillna(True).to_numpy(dtype=bool)
                report("schema.pattern", name, present & ~ok, f"must match {prop['pattern']}", _pattern_hint(name))
    return findings


def _pattern_hint(column: str) -> str:
    if "path" in column:
        return "use a path relative to the dataset directory, without '..', backslashes or a leading '/'"
    if "sha256" in column:
        return "write the lower-case hex SHA-256 of the file"
    return "fix the value to match the pattern"


def _dtype_matches(s: pd.Series, base: type) -> bool:
    dt = s.dtype
    if base is datetime:
        return isinstance(dt, pd.DatetimeTZDtype)
    if base is list:
        return False  # object columns: checked cell by cell
    if base is str:
        return pd.api.types.is_string_dtype(dt) and not pd.api.types.is_object_dtype(dt)
    if base is bool:
        return pd.api.types.is_bool_dtype(dt)
    if base is int:
        return pd.api.types.is_integer_dtype(dt) and not pd.api.types.is_bool_dtype(dt)
    return (pd.api.types.is_float_dtype(dt) or pd.api.types.is_integer_dtype(dt)) and not pd.api.types.is_bool_dtype(dt)


def to_arrow(table: str, df: pd.DataFrame) -> pa.Table:
    """Arrow table with the table's exact schema (column order, types, nullability)."""
    schema = arrow_schema(table)
    arrays = []
    for f in schema:
        s = df[f.name]
        if f.type == pa.string():
            values = s.astype("string")
        elif f.type == pa.int64():
            values = s.astype("Int64")
        elif f.type == pa.float64():
            values = s.astype("Float64")
        elif f.type == TIMESTAMP_TYPE:
            values = s.astype(_PANDAS_TYPES[datetime])
        elif pa.types.is_list(f.type):
            values = [_as_list(v) for v in s]
        else:
            values = s.astype("boolean")
        arrays.append(pa.array(values, type=f.type, from_pandas=True))
    return pa.Table.from_arrays(arrays, schema=schema)


def upgrade_arrow(table: str, tab: pa.Table) -> pa.Table:
    """A table file written before timestamps and lists were column types, in today's types.

    Earlier files hold ``created_at`` as ISO 8601 text and ``unsolved`` as '; '-joined text, and lack the columns
    of ``ADDED_COLUMNS`` (read as null).
    A column whose text does not convert is left as it is, for the validator to report.
    """
    want = arrow_schema(table)
    for name in ADDED_COLUMNS.get(table, ()):  # a file written before the column was: null in every row
        if name not in tab.column_names:
            tab = tab.append_column(want.field(name), pa.nulls(tab.num_rows, want.field(name).type))
    cols, changed = [], False
    for name in tab.column_names:
        c = tab.column(name)
        target = want.field(name).type if name in want.names else None
        if target is not None and c.type in (pa.string(), pa.large_string()) and target != c.type:
            try:
                if target == TIMESTAMP_TYPE:
                    c = pc.cast(c, TIMESTAMP_TYPE)
                elif pa.types.is_list(target):
                    # pyarrow-stubs 20 type the compute functions for Array alone; a ChunkedArray is as good
                    c = pc.split_pattern(c, "; ").cast(target)  # type: ignore[call-overload]
                changed = True
            except (pa.ArrowInvalid, pa.ArrowNotImplementedError):
                pass
        cols.append(c)
    if not changed:
        return tab
    fields = [
        want.field(n) if n in want.names and want.field(n).type == c.type else pa.field(n, c.type)
        for n, c in zip(tab.column_names, cols)
    ]
    # pyarrow-stubs 20 want dict[bytes | str, bytes | str] (invariant), and type a schema's metadata dict[bytes, bytes]
    metadata = want.metadata if tab.schema.metadata else None
    return pa.Table.from_arrays(cols, schema=pa.schema(fields, metadata=metadata))  # type: ignore[arg-type]


def from_arrow(table: str, tab: pa.Table) -> pd.DataFrame:
    mapping = {
        pa.string(): pd.StringDtype(),
        pa.large_string(): pd.StringDtype(),
        pa.int64(): pd.Int64Dtype(),
        pa.float64(): pd.Float64Dtype(),
        pa.bool_(): pd.BooleanDtype(),
    }
    df = tab.to_pandas(types_mapper=mapping.get)
    for f in tab.schema:
        if pa.types.is_list(f.type):  # numpy arrays from Arrow; lists are what records hold
            df[f.name] = pd.Series(
                [None if v is None else [str(x) for x in v] for v in df[f.name]], dtype=object, index=df.index
            )
    return df


SCHEMA_DIR = Path(__file__).resolve().parent.parent / "schemas"


def write_schema_files(directory: Path = SCHEMA_DIR) -> list[Path]:
    """Write ``<table>.schema.json`` for every table; returns the paths written."""
    written = []
    for table in TABLES:
        path = directory / f"{table}.schema.json"
        path.write_text(json.dumps(json_schema(table), indent=2) + "\n", encoding="utf-8")
        written.append(path)
    return written


if __name__ == "__main__":
    for p in write_schema_files(Path(sys.argv[1]) if len(sys.argv) > 1 else SCHEMA_DIR):
        print(p)
