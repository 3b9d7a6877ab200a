"""A C3D file's markers in the Plug-in Gait template's roles: the mapping file, role order, gap filling.

A mapping file (JSON, role -> the file's marker label) names markers of another
marker set; without one, labels are the roles (:func:`choreo.dataset.mocap.skeleton.resolve_roles`).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from choreo.dataset.mocap import skeleton as sk
from choreo.dataset.mocap.gaps import FillResult, FillSettings, fill_gaps
from choreo.dataset.mocap.io import MarkerData, MocapError


def read_mapping(path: Path | None) -> dict[str, str] | None:
    """A mapping file: JSON object role -> marker label (raises MocapError naming the file)."""
    if path is None:
        return None
    try:
        raw = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise MocapError(f"{path}: no such mapping file") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise MocapError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(raw, dict) or not all(isinstance(k, str) and isinstance(v, str) for k, v in raw.items()):
        raise MocapError(f"{path}: a mapping file is a JSON object of role -> marker label strings")
    return raw


def role_markers(d: MarkerData, mapping: dict[str, str] | None = None) -> np.ndarray:
    """(n_frames, 41, 3) [mm] of a file's markers in template role order (raises MocapError)."""
    try:
        roles = sk.resolve_roles(d.labels, mapping, source=d.source)
    except sk.TemplateError as exc:
        raise MocapError(str(exc)) from None
    return sk.role_array(d.positions_mm, roles)


def fill_file(
    d: MarkerData, settings: FillSettings = FillSettings(), mapping: dict[str, str] | None = None
) -> FillResult:
    """Gap-fill a file's markers in role order (rigid clusters of the Plug-in Gait template)."""
    return fill_gaps(role_markers(d, mapping), sk.PLUG_IN_GAIT_ROLES, d.frame_rate_hz, settings, sk.RIGID_CLUSTERS)
