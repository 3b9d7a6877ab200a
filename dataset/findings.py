"""Findings: what the validator (and the schema check of every write) reports.

A finding names the table, the key of the record (the dance name, the CAU, the
file), says what is wrong with both values, and what to do. Codes are stable:
tools and tests match on them. The catalogue of codes lives in
:data:`choreo.dataset.validate.CODES`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Literal

Severity = Literal["error", "warning", "info"]
SEVERITY_ORDER = {"error": 0, "warning": 1, "info": 2}


@dataclass(frozen=True)
class Finding:
    severity: Severity
    code: str
    table: str
    key: str
    message: str
    fix: str = ""

    def as_dict(self) -> dict[str, str]:
        return asdict(self)

    def as_text(self) -> str:
        text = f"{self.severity.upper():7} {self.code:26} {self.table}[{self.key}]: {self.message}"
        return f"{text} -> {self.fix}" if self.fix else text


def sort_findings(findings: list[Finding]) -> list[Finding]:
    return sorted(findings, key=lambda f: (SEVERITY_ORDER[f.severity], f.code, f.table, f.key))
