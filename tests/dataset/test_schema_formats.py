"""The schemas' ``format: date-time`` is checked: a time of the right form that is no real time is refused."""

from __future__ import annotations

import json

import pytest
from test_validate_codes import created_at_as_text, force_table

from choreo.cli import EXIT_INPUT, main
from choreo.dataset.schema import check_table
from choreo.dataset.store import Dataset, DatasetError
from choreo.dataset.validate import validate
from choreo.schemas import FORMAT_CHECKER

# Each matches the ISO pattern the tables and the manifest used alone (four digits, two, two, ...): only the format
# check sees that it is no time.
NOT_A_TIME = ["2024-02-30T10:00:00Z", "2023-02-29T10:00:00Z", "2024-13-01T00:00:00Z", "2024-05-01T24:30:00Z"]


def test_date_time_is_checked_at_all():
    # jsonschema skips "date-time" without rfc3339-validator, silently; the base install has it
    assert "date-time" in FORMAT_CHECKER.checkers
    assert FORMAT_CHECKER.conforms("2024-02-29T10:00:00.123456Z", "date-time")
    assert not FORMAT_CHECKER.conforms("2024-02-30T10:00:00Z", "date-time")


@pytest.mark.parametrize("value", NOT_A_TIME)
def test_a_table_time_that_is_no_time_is_a_finding_naming_file_record_and_value(demo, value):
    df = created_at_as_text(demo, value)
    (f,) = check_table("choreographies", df, "tables/choreographies.x.parquet")
    assert (f.severity, f.code, f.table, f.key) == ("error", "schema.format", "choreographies", "DEMO_W_1/1")
    assert f.message == (
        "tables/choreographies.x.parquet: column 'created_at' must be a real UTC time (RFC 3339 date-time, e.g. "
        f"2024-05-01T12:00:00Z), got '{value}'"
    )


def test_real_times_as_text_pass(demo):
    assert check_table("choreographies", created_at_as_text(demo, "2024-02-29T23:59:59.5Z"), "x") == []


def test_validate_reports_it_and_stops_before_the_meaning_checks(demo, capsys):
    force_table(demo, "choreographies", created_at_as_text(demo, "2024-02-30T10:00:00Z"))
    report = validate(demo)
    assert [(f.code, f.key) for f in report.findings] == [("schema.format", "DEMO_W_1/1")]
    assert demo.manifest().tables["choreographies"].path in report.findings[0].message
    assert main(["validate", str(demo.root)]) == 1
    assert "got '2024-02-30T10:00:00Z'" in capsys.readouterr().out


@pytest.mark.parametrize("field", ["updated_at", "import_report/imported_at"])
def test_a_manifest_time_that_is_no_time_is_refused_naming_it(demo, capsys, field):
    m = json.loads(demo.manifest_path.read_text())
    if field == "updated_at":
        m["updated_at"] = "2024-02-30T10:00:00Z"
    else:
        m["import_report"] = {"source": "x", "imported_at": "2024-02-30T10:00:00Z"}
    demo.manifest_path.write_text(json.dumps(m))
    says = f"field '{field}' breaks schemas/manifest.schema.json: '2024-02-30T10:00:00Z' is not a 'date-time'"
    with pytest.raises(DatasetError, match=f"dataset.json: {says}"):
        Dataset.open(demo.root)
    assert main(["validate", str(demo.root)]) == EXIT_INPUT
    assert says in capsys.readouterr().err
