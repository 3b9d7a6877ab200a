"""JSON Schemas (draft 2020-12) of the dataset's tables, its manifest and the release format.

``<table>.schema.json`` files are derived from :mod:`choreo.dataset.records` by
``python -m choreo.dataset.schema``; ``manifest.schema.json`` and
``choreonet_dance.schema.json`` are written by hand.

Every check against them goes through :func:`validator`, which checks ``format`` too: a
``date-time`` must be a real RFC 3339 time (``2024-02-30T10:00:00Z`` is refused, not only a
string of the wrong form).
"""

from __future__ import annotations

import json
from functools import cache
from importlib import resources
from typing import Any

import jsonschema

# jsonschema checks "date-time" only where rfc3339-validator is installed (a base dependency), and skips it
# silently otherwise; a test keeps it installed.
FORMAT_CHECKER = jsonschema.Draft202012Validator.FORMAT_CHECKER


@cache
def load(name: str) -> dict[str, Any]:
    """The schema ``schemas/<name>.schema.json``."""
    text = resources.files(__name__).joinpath(f"{name}.schema.json").read_text(encoding="utf-8")
    return json.loads(text)


def validator(schema: str | dict[str, Any]) -> jsonschema.Draft202012Validator:
    """A draft 2020-12 validator of the schema named ``schema`` (or given), formats checked."""
    return jsonschema.Draft202012Validator(
        load(schema) if isinstance(schema, str) else schema, format_checker=FORMAT_CHECKER
    )
