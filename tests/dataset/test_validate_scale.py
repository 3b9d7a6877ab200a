"""The validator's vectorised meaning checks: the same answers as the plain pandas formulation.

The key and time checks at 100,000 dances work on encoded columns (the current steps
joined once, CAU sequences bucketed by hash). Here they are held against the
straightforward merge / sort / join on random tables, and a dataset with one
defect of each kind, placed by hand, must give exactly those findings.
"""

from __future__ import annotations

import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from choreo.dataset.choreography import latest
from choreo.dataset.schema import coerce_frame
from choreo.dataset.store import Dataset
from choreo.dataset.validate import _dup_sequences, _revisions_with_steps, _Tables, validate

CAUS = ["W-1-1", "W-2-1", "W-3-1", "NIL"]


@st.composite
def tables(draw):
    """Choreographies with 1-3 revisions and their steps in shuffled order, some revisions
    without steps, some steps without a revision, some duplicated step rows."""
    n = draw(st.integers(1, 8))
    ch_rows, st_rows = [], []
    for d in range(n):
        for rev in range(1, draw(st.integers(1, 3)) + 1):
            ch_rows.append(
                {
                    "choreography_id": f"D{d}",
                    "revision": rev,
                    "name": f"DANCE_{d % 5}",
                    "track_id": "t",
                    "dance_type": "W",
                }
            )
            if draw(st.booleans()) or rev == 1:
                seq = draw(st.lists(st.sampled_from(CAUS), min_size=1, max_size=5))
                st_rows += [
                    {"choreography_id": f"D{d}", "revision": rev, "position": p, "cau": c} for p, c in enumerate(seq)
                ]
    if draw(st.booleans()):
        st_rows.append({"choreography_id": "GHOST", "revision": 1, "position": 0, "cau": "W-1-1"})
    if st_rows and draw(st.booleans()):
        st_rows.append(dict(st_rows[draw(st.integers(0, len(st_rows) - 1))]))
    order = draw(st.permutations(range(len(st_rows))))
    ch = pd.DataFrame(ch_rows).astype(
        {
            "choreography_id": "string",
            "name": "string",
            "track_id": "string",
            "dance_type": "string",
            "revision": "Int64",
        }
    )
    steps = pd.DataFrame([st_rows[i] for i in order], columns=["choreography_id", "revision", "position", "cau"])
    steps = steps.astype({"choreography_id": "string", "cau": "string", "revision": "Int64", "position": "Int64"})
    return _Tables({"choreographies": ch, "steps": steps})


@settings(max_examples=200, deadline=None)
@given(tables())
def test_current_steps_are_the_merge_in_dance_order(t):
    ch = latest(t["choreographies"])
    want = t["steps"].merge(
        ch[["choreography_id", "revision", "name", "dance_type", "track_id"]],
        on=["choreography_id", "revision"],
        how="inner",
    )
    want = want.sort_values(["choreography_id", "position"], kind="stable").reset_index(drop=True)
    got_ch, got = t.current
    pd.testing.assert_frame_equal(got_ch, ch)
    pd.testing.assert_frame_equal(got, want)


def test_steps_without_any_choreography_have_no_current_steps():
    ch = pd.DataFrame({"choreography_id": [], "revision": [], "name": [], "track_id": [], "dance_type": []}).astype(
        {
            "choreography_id": "string",
            "name": "string",
            "track_id": "string",
            "dance_type": "string",
            "revision": "Int64",
        }
    )
    steps = pd.DataFrame({"choreography_id": ["GHOST"], "revision": [1], "position": [0], "cau": ["NIL"]}).astype(
        {"choreography_id": "string", "cau": "string", "revision": "Int64", "position": "Int64"}
    )
    _, cur = _Tables({"choreographies": ch, "steps": steps}).current
    assert cur.empty and list(cur.columns) == [
        "choreography_id",
        "revision",
        "position",
        "cau",
        "name",
        "dance_type",
        "track_id",
    ]


@pytest.mark.slow
@settings(max_examples=200, deadline=None)
@given(tables())
def test_shared_sequences_are_those_of_the_joined_names(t):
    _, steps = t.current
    seq = steps.groupby("choreography_id", sort=False)["cau"].agg(" ".join)
    want = [(s, sorted(ids)) for s, ids in seq.groupby(seq).groups.items() if len(ids) > 1]
    got = [(s, sorted(ids)) for s, ids in _dup_sequences(steps, t)] if len(steps) else []
    assert got == want


@settings(max_examples=200, deadline=None)
@given(tables())
def test_revisions_with_steps_are_the_distinct_pairs(t):
    want = pd.MultiIndex.from_frame(t["steps"][["choreography_id", "revision"]].drop_duplicates())
    assert _revisions_with_steps(t).equals(want)
    assert list(_revisions_with_steps(t)) == list(want)


def _dataset(root) -> Dataset:
    """200 Waltz dances of 12 steps on 100 tracks. CAU k of dance d is W-(((d // 7^(k mod 3)) mod 7 + k) mod 7 + 1)-1:
    steps 0-2 spell d in base 7, so every sequence differs."""
    ds = Dataset.create(root)
    lib = pd.DataFrame(
        {
            "cau": [f"W-{f}-1" for f in range(1, 8)] + ["NIL"],
            "dance_type": ["W"] * 7 + [None],
            "kind": ["motion"] * 7 + ["special"],
            "n_beats": [3] * 7 + [1],
            "figure": list(range(1, 8)) + [None],
            "variant": [1] * 7 + [None],
        }
    )
    tracks = pd.DataFrame(
        {
            "track_id": [f"t{i}" for i in range(100)],
            "dance_type": "W",
            "title": "x",
            "path": [f"audio/{i:064x}.mp3" for i in range(100)],
            "sha256": None,
            "duration_s": 120.0,
            "header_duration_s": 120.0,
            "sample_rate_hz": 44100,
            "n_channels": 2,
            "release_dance_id": None,
        }
    )
    ch, rows = [], []
    for d in range(200):
        ch.append(
            {
                "choreography_id": f"D{d}",
                "revision": 1,
                "name": f"DANCE_W_{d}",
                "track_id": f"t{d % 100}",
                "dance_type": "W",
                "annotator": f"a{d // 100}",
                "status": "approved",
                "start_s": 1.0,
                "end_s": 1.0 + 36 * 60 / 87,
                "grid_offset_beat": None,
                "created_at": "2026-01-01T00:00:00Z",
                "comment": None,
                "release_order": None,
            }
        )
        caus = [f"W-{((d // 7 ** (k % 3)) % 7 + k) % 7 + 1}-1" for k in range(12)]
        rows += [
            {"choreography_id": f"D{d}", "revision": 1, "position": k, "cau": c, "start_beat": 3 * k, "n_beats": 3}
            for k, c in enumerate(caus)
        ]
    ch, steps = pd.DataFrame(ch), pd.DataFrame(rows)
    with ds.transaction("scale test") as txn:
        for name, df in (("tracks", tracks), ("caus", lib), ("choreographies", ch), ("steps", steps)):
            txn.write(name, coerce_frame(name, df))
    return ds


def test_one_defect_of_each_kind_among_200_dances(tmp_path):
    ds = _dataset(tmp_path / "ds")
    clean = validate(ds, check_files=False)
    assert not [f for f in clean.findings if f.code.startswith(("key.", "dup.", "ref.", "time."))], [
        f.as_text() for f in clean.findings
    ]
    with ds.transaction("defects") as txn:
        ch, st = txn.read("choreographies"), txn.read("steps")
        d7 = st[st["choreography_id"] == "D7"]
        st = pd.concat(
            [st, d7.assign(choreography_id="D7c"), d7.head(1).assign(choreography_id="GHOST")]
        )  # a copied dance, orphan steps
        ch = pd.concat(
            [ch, ch[ch["choreography_id"] == "D7"].assign(choreography_id="D7c", name="DANCE_W_7c", annotator="b")]
        )
        # D8 is revised: its current revision 2 keeps the first 4 steps, with a wait of two beats at step 2
        d8 = st[(st["choreography_id"] == "D8") & (st["position"] < 4)].assign(revision=2)
        d8.loc[d8["position"] == 2, ["cau", "n_beats"]] = ["NIL", 2]
        d8.loc[d8["position"] == 3, "start_beat"] = 8
        st = pd.concat([st, d8])
        ch = pd.concat([ch, ch[ch["choreography_id"] == "D8"].assign(revision=2, end_s=1.0 + 11 * 60 / 87)])
        ch = pd.concat([ch, ch[ch["choreography_id"] == "D9"].assign(revision=2)])  # a revision without steps
        st = st.reset_index(drop=True)
        st.loc[(st["choreography_id"] == "D20") & (st["position"] == 5), "start_beat"] = 17  # 2 beats uncovered
        st.loc[(st["choreography_id"] == "D21") & (st["position"] == 3), "cau"] = "C-1-1"  # not in the library
        st = pd.concat(
            [st, st[(st["choreography_id"] == "D8") & (st["revision"] == 1) & (st["position"] == 0)]]
        )  # a duplicated row of an old revision
        ch.loc[ch["choreography_id"] == "D23", "track_id"] = "nope"
        ch.loc[ch["choreography_id"] == "D24", "end_s"] = 150.0  # past the 120 s audio
        txn.write("choreographies", ch.reset_index(drop=True))
        txn.write("steps", st.reset_index(drop=True))
    got = {
        (f.code, f.key)
        for f in validate(ds, check_files=False).findings
        if f.code.startswith(("key.", "dup.", "ref.", "time."))
    }
    assert got == {
        ("dup.dance_sequence", "DANCE_W_7"),
        ("ref.steps_orphan", "GHOST rev 1"),
        ("ref.no_steps", "D9 rev 2"),
        ("time.nil_beats", "DANCE_W_8 step 2 (NIL)"),
        ("time.gap", "DANCE_W_20 step 5 (W-6-1)"),  # ((20 // 49) mod 7 + 5) mod 7 + 1 = 6
        ("ref.cau", "DANCE_W_21 step 3 (C-1-1)"),
        ("key.duplicate", "D8/1/0"),
        ("ref.track", "DANCE_W_23"),
        ("time.beyond_audio", "DANCE_W_24"),
        ("time.tempo", "DANCE_W_24"),  # 36 beats in 149 s
    }
