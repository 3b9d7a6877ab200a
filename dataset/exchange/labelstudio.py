"""Label Studio: tasks with pre-annotations out, completed annotations back.

Export: one task per dance, ``data`` naming the audio, the track, the dance and the revision
the pre-annotation shows; its ``predictions`` hold the steps as audio regions (``labels`` results
of the ``cau`` control on the ``audio`` object, start and end in seconds). The labelling config
lists the dance types' CAUs as labels.

Import: Label Studio's JSON export (a list of tasks with ``annotations``). Each completed
annotation (not cancelled, with regions) becomes the segments of one revision by the person who
completed it: ``completed_by`` as Label Studio writes it, a user object (email, name) or a user id
that the caller maps to a name.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence
from xml.sax.saxutils import quoteattr

from choreo.dataset.exchange.checks import check_schema, clean_name, count, short, strict_json
from choreo.dataset.exchange.segments import Segment
from choreo.dataset.store import DatasetError

FROM_NAME = "cau"
TO_NAME = "audio"


def labeling_config(caus: Sequence[str]) -> str:
    labels = "\n".join(f"    <Label value={quoteattr(c)}/>" for c in caus)
    return (
        f'<View>\n  <Header value="$title"/>\n  <Labels name="{FROM_NAME}" toName="{TO_NAME}" '
        f'choice="single">\n{labels}\n'
        f'  </Labels>\n  <Audio name="{TO_NAME}" value="$audio"/>\n</View>\n'
    )


def task(data: dict[str, Any], segments: Sequence[Segment], model_version: str) -> dict[str, Any]:
    result = [
        {
            "id": f"s{i}",
            "from_name": FROM_NAME,
            "to_name": TO_NAME,
            "type": "labels",
            "origin": "prediction",
            "value": {"start": round(s.start_s, 6), "end": round(s.end_s, 6), "channel": 0, "labels": [s.label]},
        }
        for i, s in enumerate(segments)
    ]
    return {"data": data, "predictions": [{"model_version": model_version, "result": result}]}


@dataclass(frozen=True)
class Completed:
    task_id: int | None
    annotation_id: int | None
    data: dict[str, Any]
    annotator: str
    segments: list[Segment]

    @property
    def tag(self) -> str:
        """Marks the revision made from it, so a second import skips it."""
        return f"label-studio task {self.task_id} annotation {self.annotation_id}"


def _who(completed_by: Any, users: dict[str, str], where: str) -> str:
    if isinstance(completed_by, dict):
        name = " ".join(str(x) for x in (completed_by.get("first_name"), completed_by.get("last_name")) if x)
        who = name.strip() or completed_by.get("email") or completed_by.get("username")
        if who:
            return clean_name(who, where)
        completed_by = completed_by.get("id")
    if completed_by is not None and str(completed_by) in users:
        return clean_name(users[str(completed_by)], where)
    raise DatasetError(
        f"{where} was completed by Label Studio user {short(completed_by)}, whose name the export does not give; "
        f"pass --user {short(completed_by).strip(chr(39))}=NAME"
    )


def read_export(text: str, source: str, users: dict[str, str] | None = None) -> list[Completed]:
    """The completed annotations of a Label Studio JSON export, in task and annotation order.

    The export is parsed strictly and checked against ``schemas/labelstudio_export.schema.json`` first: a field of
    the wrong type, a number that is not one, a task with a revision past any dance's is refused with its place.
    """
    tasks = strict_json(text, source)
    check_schema(tasks, "labelstudio_export", source)
    out = []
    for ti, t in enumerate(tasks):
        for ai, a in enumerate(t.get("annotations") or []):
            where = f"{source}: task {short(t.get('id', ti + 1))} annotation {short(a.get('id', ai + 1))}"
            if a.get("was_cancelled") or not a.get("result"):
                continue
            segs = []
            for r in a["result"]:
                if r.get("from_name") != FROM_NAME or r.get("type") != "labels":
                    continue
                v = r["value"]  # its types checked by the schema
                segs.append(Segment(float(v["start"]), float(v["end"]), v["labels"][0]))
                count(len(segs), source, "regions")
            if segs:
                out.append(
                    Completed(
                        t.get("id"), a.get("id"), t["data"], _who(a.get("completed_by"), users or {}, where), segs
                    )
                )
    return out
