"""Validation findings as JUnit XML, the report format CI systems show as test results.

One ``<testsuite>`` per table, one ``<testcase>`` per finding, named by its code and record
(``time.beyond_audio choreographies[DANCE_T_7]``): an error is a ``<failure>`` with the message
and the fix; a warning is a failure under ``strict`` (as it fails ``choreo validate --strict``) and
otherwise, like an info, a passed case whose ``<system-out>`` says it, so that it is seen without
failing the build. A table without findings is one passed case, so a report shows every table
checked. Written with the standard library's :mod:`xml.etree.ElementTree`.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from collections.abc import Iterable

from choreo.dataset.findings import Finding

# XML 1.0 has no way to write most control characters, even escaped; data can put them in a message
_NOT_XML = re.compile("[^\t\n\r\x20-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]")


def _xml_text(text: str) -> str:
    return _NOT_XML.sub(lambda m: f"\\x{ord(m.group()):02x}" if ord(m.group()) < 0x100 else "\ufffd", text)


def junit_xml(
    findings: list[Finding], tables: Iterable[str], strict: bool = False, elapsed_s: float = 0.0, name: str = "choreo"
) -> str:
    """The findings as a JUnit XML document (text, with its XML declaration).

    ``tables`` are the tables checked (each gets a suite, with or without findings); findings of
    other tables (the manifest's, say) get suites of their own. ``strict`` makes warnings failures.
    ``elapsed_s`` is the validation's wall time [s], reported on the root element.
    """
    fails = {"error", "warning"} if strict else {"error"}
    by_table: dict[str, list[Finding]] = {t: [] for t in tables}
    for f in findings:
        by_table.setdefault(f.table, []).append(f)
    root = ET.Element("testsuites", name=name, time=f"{elapsed_s:.3f}")
    for table, found in by_table.items():
        suite = ET.SubElement(root, "testsuite", name=f"{name}: {table}")
        if not found:
            ET.SubElement(suite, "testcase", classname=table, name=f"{table}: no findings")
        for f in found:
            case = ET.SubElement(suite, "testcase", classname=table, name=_xml_text(f"{f.code} {f.table}[{f.key}]"))
            said = _xml_text(f"{f.message} -> {f.fix}" if f.fix else f.message)
            if f.severity in fails:
                failure = ET.SubElement(case, "failure", type=f.code, message=_xml_text(f.message))
                failure.text = f"{f.severity.upper()} {f.code} {_xml_text(f'{f.table}[{f.key}]')}: {said}"
            else:
                ET.SubElement(case, "system-out").text = f"{f.severity.upper()} {f.code}: {said}"
        n_failures = sum(f.severity in fails for f in found)
        suite.set("tests", str(max(len(found), 1)))
        suite.set("failures", str(n_failures))
        suite.set("errors", "0")
        suite.set("skipped", "0")
    root.set("tests", str(sum(int(s.get("tests", "0")) for s in root)))
    root.set("failures", str(sum(int(s.get("failures", "0")) for s in root)))
    root.set("errors", "0")
    ET.indent(root)
    return ET.tostring(root, encoding="unicode", xml_declaration=True) + "\n"
