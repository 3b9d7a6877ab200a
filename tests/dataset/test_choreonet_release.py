"""The real ChoreoNet release: import, validate (pinned findings), export, re-import."""

from __future__ import annotations

import json
import shutil
from collections import Counter

import pytest

from choreo.dataset.recipes.choreonet import export_release, import_release
from choreo.dataset.store import Dataset
from choreo.dataset.validate import validate

pytestmark = pytest.mark.realdata

# What the validator finds on ../shared/choreonet; a change here is a change in behaviour.
PINNED_ERRORS = {
    ("empty.cell", "T-0-0@17"),  # movement_interval.csv row 45: T-0-0 in 17.c3d has no beats
    ("file.audio_truncated", "R-6"),  # music/R/6.mp3 decodes 4.2 s short of its header
    ("file.audio_truncated", "T-7"),  # music/T/7.mp3 decodes 96.5 s of a claimed 259.7 s
    ("time.beyond_audio", "DANCE_T_7"),  # ...and DANCE_T_7 ends at 253 s
}
PINNED_WARNINGS = {
    ("time.tempo", "DANCE_T_5"),  # 480 beats in 102.4 s: 281 bpm, a tempo octave
    ("clip.special", "NIL@15"),  # NIL has a 360-frame clip in 15.c3d
    ("clip.half_rate", "NIL@15"),
    ("clip.overlap", "R-21-1@ll_lb_06_2"),  # starts 2 frames before R-20-1 ends
    ("dup.cau_clips", "T-0-0"),  # two clips for one CAU name
    ("agree.step_beats", "DANCE_T_1 step 43 (T-11-2)"),  # 4 beats in dances, 6 in its clip
    ("agree.step_beats", "DANCE_T_1 step 44 (T-19-1)"),  # 6 beats in dances, 4 in its clip
    ("agree.step_beats", "DANCE_T_9 step 34 (T-11-1)"),  # once 6 beats, its clip 2
    ("file.missing", "20"),  # raw_c3d/20.c3d, most Waltz clips
    ("file.missing", "C-9"),
    ("file.missing", "T-1"),
}


@pytest.fixture(scope="module")
def report(release_ds):
    return validate(release_ds)


def test_import_counts(release_ds):
    t = release_ds.read_tables()
    assert len(t["choreographies"]) == 57
    assert len(t["clips"]) == 165
    assert t["choreographies"]["annotator"].eq("choreonet-release").all()
    missing = release_ds.manifest().import_report["missing_files"]
    assert "raw_c3d/20.c3d" in missing and len([m for m in missing if m.startswith("music/")]) == 10
    assert len(t["tracks"]) == 57 and t["tracks"]["sha256"].notna().sum() == 47


def test_pinned_errors(report):
    assert {(f.code, f.key) for f in report.findings if f.severity == "error"} == PINNED_ERRORS
    assert report.exit_code() == 1


def test_pinned_warnings(report):
    got = {(f.code, f.key) for f in report.findings if f.severity == "warning"}
    assert PINNED_WARNINGS <= got
    no_motion = {f.key for f in report.findings if f.code == "coverage.no_motion"}
    assert len(no_motion) == 30 and all(k.startswith("W-") for k in no_motion)  # all because 20.c3d is absent


def test_messages_carry_both_values(report):
    f = next(f for f in report.findings if f.code == "time.beyond_audio")
    assert "253.00 s" in f.message and "96.55 s" in f.message and f.fix
    f = next(f for f in report.findings if f.code == "time.tempo")
    assert "281.2 bpm" in f.message and "octave" in f.message


def test_export_is_byte_identical(release, release_ds, tmp_path):
    out = tmp_path / "out"
    n = export_release(release_ds, out)
    assert n["dances"] == 57
    for rel in [
        "choreography/C.json",
        "choreography/R.json",
        "choreography/T.json",
        "choreography/W.json",
        "movement_interval.csv",
    ]:
        assert (out / rel).read_bytes() == (release / rel).read_bytes(), rel
    assert sorted(p.name for p in (out / "raw_c3d").iterdir()) == sorted(
        p.name for p in (release / "raw_c3d").iterdir()
    )
    assert sum(1 for _ in (out / "music").rglob("*.mp3")) == 47


def test_reimport_skips_work_and_keeps_revisions(release, release_ds, tmp_path):
    dst = tmp_path / "ds"
    shutil.copytree(release_ds.root, dst)
    s = import_release(release, dst)
    assert (s.dances_added, s.dances_revised, s.dances_unchanged, s.files_copied) == (0, 0, 57, 0)
    assert s.files_known == 80


def test_changed_release_appends_a_revision(release, tmp_path):
    src = tmp_path / "src"
    (src / "choreography").mkdir(parents=True)
    shutil.copy(release / "movement_interval.csv", src)
    for t in "CRTW":
        shutil.copy(release / "choreography" / f"{t}.json", src / "choreography")
    dst = tmp_path / "ds"
    import_release(src, dst)
    dances = json.loads((src / "choreography" / "W.json").read_text())
    dances[0]["movements"][1] = "W-3-1"
    (src / "choreography" / "W.json").write_text(json.dumps(dances))
    s = import_release(src, dst)
    assert (s.dances_revised, s.dances_unchanged) == (1, 56)
    ch = Dataset.open(dst).read("choreographies")
    assert ch[ch["name"] == dances[0]["name"]]["revision"].tolist() == [1, 2]


def test_start_offsets_on_the_detected_grids(release_grids):
    """Placed on their detected grids, 10 of the 12 tracks' dances start more than a quarter beat off a beat (33 of
    the release's 47, benchmarks/start_offsets.py); only the two whose steps cannot fit the grid from its first beat
    (a tempo octave, a truncated file) warn."""
    rep = validate(release_grids, check_files=False)
    starts = Counter(f.severity for f in rep.findings if f.code.startswith("align.start"))
    assert starts == {"info": 8, "warning": 2}
    assert {f.key for f in rep.findings if f.code == "align.start_off_grid"} == {"DANCE_T_5", "DANCE_T_7"}
    infos = {f.key: f for f in rep.findings if f.code == "align.start_offset"}
    assert "4.57 beats (3.06 s) before the first detected beat" in infos["DANCE_W_16"].message
    assert "fits the grid from that beat" in infos["DANCE_W_16"].message
    assert "+0.50 beats" in infos["DANCE_R_3"].message  # halfway between beats, still information
    # the grid's other findings do not depend on the start rule
    assert Counter(f.code for f in rep.findings if f.code in ("time.grid_budget", "align.beyond_grid")) == {
        "time.grid_budget": 4,
        "align.beyond_grid": 3,
    }
