"""Import of malformed releases (exit 2, nothing written) and the export/import round trip."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from choreo.dataset.recipes.choreonet import export_release, import_release
from choreo.dataset.store import Dataset, DatasetError

HEADER = "c3d_file,movement_tag,fake_start_frame,fake_end_frame,start_frame,end_frame,beats"
GOOD_DANCE = {
    "name": "DANCE_W_1",
    "dance_type": "W",
    "dance_id": 1,
    "start_pos": 0,
    "end_pos": 100,
    "movements": ["W-0-1", "W-1-1"],
    "durations": [6, 3],
}
GOOD_CSV = f"{HEADER}\r\n5,W-0-1,1,100,0,200,6\r\n5,W-1-1,101,150,200,300,3"


def write_release(
    root: Path, dances=None, csv: str | None = GOOD_CSV, raw_json: str | None = None, name: str = "W"
) -> Path:
    (root / "choreography").mkdir(parents=True, exist_ok=True)
    text = raw_json if raw_json is not None else json.dumps([GOOD_DANCE] if dances is None else dances)
    (root / "choreography" / f"{name}.json").write_text(text)
    if csv is not None:
        (root / "movement_interval.csv").write_text(csv, newline="")
    return root


def bad(**kw):
    return {**GOOD_DANCE, **kw}


CASES = [
    ("malformed JSON", dict(raw_json='[{"name": '), r"W\.json: not valid JSON"),
    ("not an array", dict(raw_json="{}"), "expected a JSON array"),
    ("wrong type", dict(dances=[bad(start_pos="zero")]), r"record 0 \(DANCE_W_1\): field 'start_pos'"),
    ("unknown dance type", dict(dances=[bad(dance_type="X")]), "field 'dance_type'"),
    ("type differs from file", dict(dances=[bad(dance_type="C")]), "dance_type is 'C' but the file holds type 'W'"),
    ("unpaired durations", dict(dances=[bad(durations=[6])]), "2 movements but 1 durations"),
    ("zero duration", dict(dances=[bad(durations=[6, 0])]), "field 'durations/1'"),
    ("reversed span", dict(dances=[bad(start_pos=100, end_pos=50)]), "end_pos 50 is not after start_pos 100"),
    ("duplicate names", dict(dances=[GOOD_DANCE, GOOD_DANCE]), "occur more than once"),
    ("CSV header", dict(csv="a,b\r\n1,2"), "header is"),
    ("CSV cell count", dict(csv=f"{HEADER}\r\n5,W-0-1,1,100"), "row 1: 4 cells"),
    ("CSV not a number", dict(csv=f"{HEADER}\r\n5,W-0-1,1,100,zero,200,6"), "row 1: column 'start_frame' is 'zero'"),
    (
        "CSV negative range",
        dict(csv=f"{HEADER}\r\n5,W-0-1,1,100,-4,200,6"),
        r"row 1 \(W-0-1\): frame range \[-4, 200\) is negative",
    ),
    ("CSV reversed range", dict(csv=f"{HEADER}\r\n5,W-0-1,1,100,300,200,6"), "empty or reversed"),
    ("CSV fractional beats", dict(csv=f"{HEADER}\r\n5,W-0-1,1,100,0,200,2.5"), "whole number"),
    ("CSV path in file name", dict(csv=f"{HEADER}\r\n../../etc/passwd,W-0-1,1,100,0,200,6"), "not a plain file name"),
    ("unknown type file", dict(name="X"), "unknown dance types"),
]


@pytest.mark.parametrize("label, kw, match", CASES, ids=[c[0] for c in CASES])
def test_bad_release_is_refused_and_nothing_written(tmp_path, label, kw, match):
    src = write_release(tmp_path / "src", **kw)
    if label == "unknown type file":
        write_release(src)  # a good W.json beside the bad X.json
    dst = tmp_path / "dst"
    with pytest.raises(DatasetError, match=match):
        import_release(src, dst)
    assert not dst.exists()


def test_bad_release_leaves_an_existing_dataset_untouched(tmp_path):
    dst = tmp_path / "dst"
    import_release(write_release(tmp_path / "good"), dst)
    before = (dst / "dataset.json").read_text()
    with pytest.raises(DatasetError):
        import_release(write_release(tmp_path / "bad", dances=[bad(durations=[1])]), dst)
    assert (dst / "dataset.json").read_text() == before


def test_absent_media_are_recorded_not_fatal(tmp_path):
    dst = tmp_path / "dst"
    summary = import_release(write_release(tmp_path / "src"), dst)
    expected = ["choreography/C.json", "choreography/R.json", "choreography/T.json", "music/W/1.mp3", "raw_c3d/5.c3d"]
    assert sorted(summary.missing) == expected
    assert Dataset.open(dst).manifest().import_report["missing_files"] == expected


cau = st.builds(lambda f, v: f"W-{f}-{v}", st.integers(0, 30), st.integers(1, 4)) | st.sampled_from(
    ["HOLD", "START", "NIL"]
)
dance = st.builds(
    lambda i, start, steps, tail: {
        "name": f"DANCE_W_{i}",
        "dance_type": "W",
        "dance_id": i,
        "start_pos": start,
        "end_pos": start + tail + sum(b for _, b in steps),
        "movements": [c for c, _ in steps],
        "durations": [b for _, b in steps],
    },
    st.integers(0, 10**6),
    st.integers(0, 10**5),
    st.lists(st.tuples(cau, st.integers(1, 16)), min_size=1, max_size=40),
    st.integers(1, 5000),
)
frame = st.one_of(st.integers(0, 10**6).map(float), st.integers(0, 10**7).map(lambda x: x / 10))
clip = st.tuples(
    st.sampled_from(["14", "ll_qq_02_2", "5"]), cau, frame, frame, st.one_of(st.none(), st.integers(1, 32))
)


@settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow]
)
@pytest.mark.slow
@given(st.lists(dance, min_size=1, max_size=8, unique_by=lambda d: d["name"]), st.lists(clip, min_size=0, max_size=12))
def test_export_import_round_trip(tmp_path_factory, dances, clips):
    root = tmp_path_factory.mktemp("rt")
    rows = []
    for c3d, tag, a, b, beats in clips:
        s, e = sorted((a, b))
        if e == s:
            e = s + 1
        half = lambda x: int(x) if float(x).is_integer() else x  # noqa: E731
        rows.append(f"{c3d},{tag},{half(s / 2 + 1)},{half(e / 2)},{half(s)},{half(e)},{'' if beats is None else beats}")
    csv = "\r\n".join([HEADER] + rows)
    src = write_release(root / "src", dances=dances, csv=csv)
    import_release(src, root / "ds")
    export_release(Dataset.open(root / "ds"), root / "out", copy_media=False)
    assert json.loads((root / "out/choreography/W.json").read_text()) == dances
    assert (root / "out/choreography/W.json").read_bytes() == (src / "choreography/W.json").read_bytes()
    assert (root / "out/movement_interval.csv").read_bytes() == csv.encode()
