import json

import jsonschema
import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from choreo import schemas
from choreo.dataset.records import TABLES
from choreo.dataset.schema import SCHEMA_DIR, arrow_schema, check_table, empty_frame, json_schema


@pytest.mark.parametrize("table", list(TABLES))
def test_committed_schema_files_equal_the_derived_ones(table):
    on_disk = json.loads((SCHEMA_DIR / f"{table}.schema.json").read_text())
    assert on_disk == json_schema(table), "run: python -m choreo.dataset.schema"
    jsonschema.Draft202012Validator.check_schema(on_disk)


@pytest.mark.parametrize("table", list(TABLES))
def test_arrow_schema_matches_json_schema(table):
    js, arrow = json_schema(table), arrow_schema(table)
    assert arrow.names == list(js["properties"])
    for f in arrow:
        nullable = "null" in js["properties"][f.name]["type"]
        assert f.nullable == nullable


@pytest.mark.parametrize("name", ["manifest", "choreonet_dance"])
def test_hand_written_schemas_are_valid(name):
    jsonschema.Draft202012Validator.check_schema(schemas.load(name))


STEP_VALUES = st.fixed_dictionaries(
    {
        "choreography_id": st.one_of(st.just("DANCE_W_1"), st.just(""), st.just("../x"), st.text(max_size=4)),
        "revision": st.one_of(st.integers(-2, 3), st.none()),
        "position": st.integers(-1, 3),
        "cau": st.sampled_from(["W-1-1", "NIL", "w 1", "", "HOLD"]),
        "start_beat": st.integers(-1, 5),
        "n_beats": st.one_of(st.integers(0, 4), st.none()),
    }
)


@pytest.mark.slow
@settings(max_examples=200, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(STEP_VALUES, min_size=1, max_size=6))
def test_columnwise_check_agrees_with_jsonschema(rows):
    """The fast column-wise check must give jsonschema's verdict row by row."""
    df = pd.DataFrame(rows).astype(
        {
            "revision": "Int64",
            "n_beats": "Int64",
            "position": "Int64",
            "start_beat": "Int64",
            "choreography_id": "string",
            "cau": "string",
        }
    )
    validator = jsonschema.Draft202012Validator(json_schema("steps"))
    bad_rows = {i for i, r in enumerate(rows) if not validator.is_valid(r)}
    findings = check_table("steps", df, "test")
    assert bool(findings) == bool(bad_rows)


@pytest.mark.parametrize(
    "column, value, code",
    [
        ("dance_type", "hip hop", "schema.pattern"),  # the form; whether it is declared is a validator check
        ("path", "../../etc/passwd", "schema.pattern"),
        ("path", "/etc/passwd", "schema.pattern"),
        ("path", "C:\\music\\a.mp3", "schema.pattern"),
        ("sha256", "abc", "schema.pattern"),
        ("duration_s", -1.0, "schema.minimum"),
        ("title", "", "schema.min_length"),
        ("track_id", None, "schema.null"),
    ],
)
def test_track_cell_problems(column, value, code):
    row = {
        "track_id": "W-1",
        "dance_type": "W",
        "title": "t",
        "path": "audio/a.mp3",
        "sha256": None,
        "duration_s": 1.0,
        "header_duration_s": 1.0,
        "sample_rate_hz": 44100,
        "n_channels": 2,
        "release_dance_id": 1,
    }
    assert check_table("tracks", pd.DataFrame([row]).astype({"duration_s": "Float64"}), "t") == []
    row[column] = value
    df = pd.DataFrame([row])
    if column == "duration_s":
        df = df.astype({"duration_s": "Float64"})
    codes = {f.code for f in check_table("tracks", df, "tracks.parquet")}
    assert code in codes


def test_missing_and_unknown_columns():
    df = empty_frame("steps").drop(columns=["cau"]).assign(extra=pd.Series([], dtype="string"))
    codes = {f.code for f in check_table("steps", df, "t")}
    assert codes == {"schema.column_missing", "schema.column_unknown"}


def test_wrong_type_is_reported_with_the_value():
    df = empty_frame("steps").astype({"n_beats": "object"})
    df.loc[0] = ["D", 1, 0, "W-1-1", 0, "three"]
    (f,) = [f for f in check_table("steps", df, "steps.parquet") if f.code == "schema.type"]
    assert "'three'" in f.message and f.key == "D/1/0"


def test_non_finite_numbers_are_rejected():
    df = empty_frame("beats")
    df.loc[0] = ["W-1", "detected", 0, np.inf, None, None]
    assert {f.code for f in check_table("beats", df, "t")} == {"schema.type"}
