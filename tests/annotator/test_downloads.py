"""The Export page's downloads: the tables zip unpacks to a dataset the validator accepts."""

import hashlib
import io
import json
import re
import subprocess
import sys
import zipfile

import pyarrow.parquet as pq

from choreo.annotator.downloads import tables_zip
from choreo.dataset.schema import arrow_schema
from choreo.dataset.store import Dataset
from choreo.dataset.validate import validate

CHOREO = [sys.executable, "-m", "choreo"]


def _unzip(data: bytes, dst):
    with zipfile.ZipFile(io.BytesIO(data)) as z:
        z.extractall(dst)
    return Dataset.open(dst)


def _findings(report):
    return sorted((f.severity, f.code, f.table, f.key) for f in report.findings)


def test_tables_zip_is_the_stored_files_under_the_manifest_names(demo, tmp_path):
    got = _unzip(tables_zip(demo), tmp_path / "unzipped")
    m = got.manifest()
    assert m.to_json() == demo.manifest().to_json()
    for name, e in m.tables.items():
        data = (got.root / e.path).read_bytes()
        assert hashlib.sha256(data).hexdigest() == e.sha256 and len(data) == e.bytes
        schema = pq.read_schema(got.root / e.path)
        assert schema.equals(arrow_schema(name), check_metadata=True), name  # descriptions and not-null flags kept
    assert not any(
        f.severity == "error" and f.code.startswith(("manifest.", "schema."))
        for f in validate(got, check_files=False).findings
    )
    assert (got.root / "README.md").read_text().startswith("---\nlicense:")
    r = subprocess.run([*CHOREO, "validate", str(got.root), "--no-files"], capture_output=True, text=True)
    r0 = subprocess.run([*CHOREO, "validate", str(demo.root), "--no-files"], capture_output=True, text=True)
    assert r.returncode == r0.returncode == 0
    assert (
        re.sub(r", [0-9.]+ s\)", ")", r.stdout)
        == re.sub(r", [0-9.]+ s\)", ")", r0.stdout)
        == "0 errors, 0 warnings, 0 infos in 172 rows (dataset revision 1)\n"
    )


def test_tables_zip_with_media_validates_with_file_checks_as_the_dataset_does(demo, tmp_path):
    data = tables_zip(demo, with_media=True)
    names = zipfile.ZipFile(io.BytesIO(data)).namelist()
    assert sum(n.startswith("audio/") for n in names) == 2 and sum(n.startswith("c3d/") for n in names) == 2
    got = _unzip(data, tmp_path / "unzipped")
    assert _findings(validate(got)) == _findings(validate(demo))
    r = subprocess.run([*CHOREO, "validate", str(got.root)], capture_output=True, text=True)
    assert r.returncode == validate(demo).exit_code(strict=False), r.stdout + r.stderr
    assert json.loads((got.root / "dataset.json").read_text())["revision"] == demo.manifest().revision


def test_tables_only_zip_reports_the_media_as_deleted_not_as_a_broken_dataset(demo, tmp_path):
    got = _unzip(tables_zip(demo), tmp_path / "unzipped")
    codes = {f.code for f in validate(got).findings if f.severity == "error"}
    assert codes == {"file.deleted"}


def test_dance_json_writes_created_at_as_iso_utc(demo):
    from choreo.annotator.downloads import dance_json

    doc = json.loads(dance_json(demo, "DEMO_W_1"))
    assert re.fullmatch(r"\d{4}-\d{2}-\d{2}T\d{2}:\d{2}:\d{2}\.\d{6}Z", doc["created_at"])
    assert doc["revision"] == 1 and doc["movements"][0] == doc["steps"][0]["cau"]
