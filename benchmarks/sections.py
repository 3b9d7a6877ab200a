"""RESULTS.md's marked sections: each ``benchmarks/results_*.py`` script but ``results_cau.py`` writes one, between
``<!-- NAME: begin -->`` and ``<!-- NAME: end -->``, and replaces only that part when it runs again."""

from __future__ import annotations

import re

SECTION = re.compile(r"<!-- (\w+): begin -->.*?<!-- \1: end -->", re.S)  # any marked section, its name as group 1


def markers(name: str) -> tuple[str, str]:
    """The begin and end lines of section ``name``."""
    return f"<!-- {name}: begin -->", f"<!-- {name}: end -->"


def replace_section(text: str, new: str, name: str) -> str:
    """``text`` with its section ``name`` replaced by ``new`` (appended when it has none)."""
    begin, end = markers(name)
    if begin in text and end in text:
        a, b = text.index(begin), text.index(end) + len(end)
        return text[:a] + new + text[b:]
    return text.rstrip("\n") + "\n\n" + new + "\n"
