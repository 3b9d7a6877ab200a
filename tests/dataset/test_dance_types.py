"""Dance types a dataset declares beyond the release's: the manifest, the card, tracks and the validator."""

from __future__ import annotations

import json

import pytest

from choreo.dataset.records import DanceType, known_dance_types
from choreo.dataset.store import Dataset, DatasetError
from choreo.dataset.tracks import add_track
from choreo.dataset.validate import validate

BREAK = DanceType(code="gBR", name="Break", beats_per_bar=4, min_bpm=80.0, max_bpm=130.0)


def audio_of(ds: Dataset) -> str:
    return str(ds.resolve(ds.read("tracks")["path"].iloc[0]))


def test_declare_is_a_commit_the_manifest_keeps(demo):
    before = demo.manifest().revision
    m = demo.declare_dance_type(BREAK)
    assert m.revision == before + 1 and m.message == "declare dance type gBR (Break)"
    again = Dataset.open(demo.root).manifest()
    assert again.dance_types == (BREAK,)
    assert json.loads(demo.manifest_path.read_text())["dance_types"] == [
        {"code": "gBR", "name": "Break", "beats_per_bar": 4, "min_bpm": 80.0, "max_bpm": 130.0}
    ]
    assert list(known_dance_types(again.dance_types)) == ["C", "R", "T", "W", "gBR"]
    assert "gBR" in demo.card_path.read_text() and "Break" in demo.card_path.read_text()
    assert validate(demo).findings == []


@pytest.mark.parametrize(
    "t, match",
    [
        (
            DanceType(code="W", name="Waltz again", beats_per_bar=3, min_bpm=60.0, max_bpm=100.0),
            "a dance type of the release",
        ),
        (
            DanceType(code="gBR", name="Break", beats_per_bar=4, min_bpm=130.0, max_bpm=80.0),
            "min_bpm 130 is not below max_bpm 80",
        ),
        (DanceType(code="gBR", name="Break", beats_per_bar=4, min_bpm=0.0, max_bpm=80.0), "min_bpm is not usable"),
        (DanceType(code="hip hop", name="Hip-hop", beats_per_bar=4, min_bpm=80.0, max_bpm=130.0), "code is not usable"),
        (
            DanceType(code="gBR", name="Break", beats_per_bar=0, min_bpm=80.0, max_bpm=130.0),
            "beats_per_bar is not usable",
        ),
        (DanceType(code="gBR", name="", beats_per_bar=4, min_bpm=80.0, max_bpm=130.0), "name is not usable"),
    ],
)
def test_a_bad_declaration_is_refused_and_nothing_written(demo, t, match):
    before = demo.manifest_path.read_bytes()
    with pytest.raises(DatasetError, match=match):
        demo.declare_dance_type(t)
    assert demo.manifest_path.read_bytes() == before


def test_a_one_beat_bar_is_not_declared_anew_but_a_manifest_holding_one_still_opens(demo):
    one = DanceType(code="gBR", name="Break", beats_per_bar=1, min_bpm=80.0, max_bpm=130.0)
    with pytest.raises(DatasetError, match="1 is less than the minimum of 2"):
        demo.declare_dance_type(one)
    m = json.loads(demo.manifest_path.read_text())
    m["dance_types"] = [one.to_json()]  # as an earlier version could declare it
    demo.manifest_path.write_text(json.dumps(m))
    assert Dataset.open(demo.root).manifest().dance_types == (one,)


def test_a_code_declared_twice_is_refused(demo):
    demo.declare_dance_type(BREAK)
    before = demo.manifest_path.read_bytes()
    with pytest.raises(DatasetError, match="declares 'gBR' a second time"):
        demo.declare_dance_type(DanceType(code="gBR", name="Breaking", beats_per_bar=4, min_bpm=90.0, max_bpm=140.0))
    assert demo.manifest_path.read_bytes() == before


def test_tracks_take_declared_types_only(demo):
    with pytest.raises(DatasetError, match=r"unknown dance type 'gBR'.*choreo dance-type add .* gBR --name NAME"):
        add_track(demo, audio_of(demo), "gBR", track_id="break-1")
    assert "break-1" not in set(demo.read("tracks")["track_id"])
    demo.declare_dance_type(BREAK)
    t = add_track(demo, audio_of(demo), "gBR", track_id="break-1")
    assert t.dance_type == "gBR"
    tracks = demo.read("tracks").set_index("track_id")
    assert tracks.loc["break-1", "dance_type"] == "gBR"
    assert validate(demo).count("error") == 0


def test_a_dataset_of_declared_types_validates_in_full(demo):
    """Tracks, CAUs and dances of a declared type: clean; the type's code checked in each table."""
    demo.declare_dance_type(BREAK)
    with demo.transaction("the waltz as a break dance") as txn:
        tracks, caus, ch, st, cl = (txn.read(n) for n in ("tracks", "caus", "choreographies", "steps", "clips"))
        rename = {c: "gBR" + c[1:] for c in caus["cau"] if c.startswith("W-")}
        txn.write("tracks", tracks.assign(dance_type=tracks["dance_type"].replace({"W": "gBR"})))
        txn.write(
            "caus", caus.assign(cau=caus["cau"].replace(rename), dance_type=caus["dance_type"].replace({"W": "gBR"}))
        )
        txn.write("choreographies", ch.assign(dance_type=ch["dance_type"].replace({"W": "gBR"})))
        txn.write("steps", st.assign(cau=st["cau"].replace(rename)))
        txn.write("clips", cl.assign(cau=cl["cau"].replace(rename)))
    assert validate(demo).findings == []
    # the declaration removed by hand: every table's use of the code is named
    m = json.loads(demo.manifest_path.read_text())
    del m["dance_types"]
    demo.manifest_path.write_text(json.dumps(m))
    hits = [(f.table, f.key) for f in validate(demo).findings if f.code == "ref.dance_type_unknown"]
    assert ("tracks", "demo-waltz") in hits and ("choreographies", "DEMO_W_1") in hits
    assert sorted(k for t, k in hits if t == "caus") == sorted(rename.values())
