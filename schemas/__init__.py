"""JSON Schemas (draft 2020-12) of the dataset's tables, its manifest and the release format.

``<table>.schema.json`` files are derived from :mod:`choreo.dataset.records` by
``python -m choreo.dataset.schema``; ``manifest.schema.json`` and
``choreonet_dance.schema.json`` are written by hand.
"""

from __future__ import annotations

import json
from functools import cache
from importlib import resources
from typing import Any


@cache
def load(name: str) -> dict[str, Any]:
    """The schema ``schemas/<name>.schema.json``."""
    text = resources.files(__name__).joinpath(f"{name}.schema.json").read_text(encoding="utf-8")
    return json.loads(text)
