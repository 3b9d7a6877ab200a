"""choreo validate --format junit: JUnit XML that CI systems read, a failed case per error finding."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import pytest
from inprocess import run_cli
from test_validate_codes import CASES

from choreo.dataset.findings import Finding
from choreo.dataset.junit import junit_xml
from choreo.dataset.records import TABLES


def _broken(ds):
    """Two errors and a warning: a dance past its audio, a step naming no CAU, a step's beats against its clip."""
    for code in ("time.beyond_audio", "ref.cau", "agree.step_beats"):
        CASES[code](ds)
    return [Finding(**f) for f in json.loads(run_cli("validate", ds.root, "--format", "json").stdout)]


def _failures(root):
    cases = [(case.get("name"), case.find("failure")) for case in root.iter("testcase")]
    return [(name, failure) for name, failure in cases if failure is not None]


@pytest.mark.parametrize("strict", [False, True])
def test_one_failure_per_error_and_per_warning_only_when_strict(demo, strict):
    findings = _broken(demo)
    failing = [f for f in findings if f.severity == "error" or (strict and f.severity == "warning")]
    assert {f.severity for f in findings} >= {"error", "warning"} and len(failing) >= 2
    p = run_cli("validate", demo.root, "--format", "junit", *(["--strict"] if strict else []))
    assert p.returncode == 1 and p.stderr == ""
    root = ET.fromstring(p.stdout)
    got = sorted((name, fail.get("type"), fail.get("message")) for name, fail in _failures(root))
    assert got == sorted((f"{f.code} {f.table}[{f.key}]", f.code, f.message) for f in failing)
    assert root.get("failures") == str(len(failing)) and root.get("tests") == str(len(list(root.iter("testcase"))))
    suites = {s.get("name"): s for s in root.iter("testsuite")}
    assert set(suites) == {f"choreo validate: {t}" for t in TABLES}
    for s in suites.values():
        assert s.get("failures") == str(len(s.findall("testcase/failure")))


def test_a_warning_without_strict_is_a_passed_case_that_says_it(demo):
    warning = next(f for f in _broken(demo) if f.severity == "warning")
    root = ET.fromstring(run_cli("validate", demo.root, "--format", "junit").stdout)
    (case,) = [c for c in root.iter("testcase") if c.get("name") == f"{warning.code} {warning.table}[{warning.key}]"]
    assert case.find("failure") is None
    assert case.findtext("system-out").startswith(f"WARNING {warning.code}: {warning.message} -> {warning.fix}")


def test_a_clean_dataset_passes_every_table(demo):
    p = run_cli("validate", demo.root, "--format", "junit", "--strict")
    assert p.returncode == 0
    root = ET.fromstring(p.stdout)
    assert root.get("failures") == "0" and not _failures(root)
    assert [c.get("name") for c in root.iter("testcase")] == [f"{t}: no findings" for t in TABLES]


def test_control_characters_from_the_data_still_make_xml():
    f = Finding("error", "ref.cau", "steps", "D\x1b[31m step 1", "CAU 'W\x00-1' is not in the library", "fix it")
    root = ET.fromstring(junit_xml([f], ["steps"]))
    (case,) = root.iter("testcase")
    assert case.get("name") == "ref.cau steps[D\\x1b[31m step 1]"
    assert case.find("failure").get("message") == "CAU 'W\\x00-1' is not in the library"


def test_list_codes_has_no_junit_form(demo):
    p = run_cli("validate", "--list-codes", "--format", "junit")
    assert p.returncode == 2 and "--list-codes prints text or json" in p.stderr
