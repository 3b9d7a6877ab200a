"""Exchange formats, driven through the command line as an annotator would use them: export,
edit in the other tool (simulated by editing the file as that tool writes it), import back."""

from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET

import numpy as np
import pandas as pd
import pytest
from inprocess import run_cli

from choreo.dataset.choreography import StepSpec, history, save_revision
from choreo.dataset.exchange import labels
from choreo.dataset.exchange.apply import dance_on_grid
from choreo.dataset.exchange.segments import Segment, specs_from_segments
from choreo.dataset.music.pipeline import load_grid
from choreo.dataset.records import Beat
from choreo.dataset.schema import frame_from_records
from choreo.dataset.store import DatasetError

WALTZ_STEPS = [
    ("NIL", 1),
    ("NIL", 1),
    ("NIL", 1),
    ("W-0-1", 6),
    ("W-1-1", 3),
    ("W-2-1", 3),
    ("W-3-1", 6),
    ("W-4-1", 3),
    ("W-1-1", 3),
    ("W-2-1", 3),
    ("W-3-1", 6),
    ("W-0-1", 6),
]


def run(*args, ok=0):
    r = run_cli(*args)
    assert r.returncode == ok, r.stdout + r.stderr
    assert "Traceback" not in r.stderr
    return r


def specs(ds, cid):
    return [(s.cau, s.n_beats) for s in dance_on_grid(ds, cid).specs]


# -- beats: Audacity and Sonic Visualiser, corrected there and brought back -----------------------


@pytest.mark.parametrize("suffix", [".txt", ".csv", ".svl"])
def test_beats_round_trip_unchanged(demo, tmp_path, suffix):
    out = tmp_path / f"beats{suffix}"
    run("export-beats", demo.root, "demo-waltz", "-o", out)
    _, before = load_grid(demo, "demo-waltz")
    run("import-beats", demo.root, "demo-waltz", out)
    _, after = load_grid(demo, "demo-waltz", "corrected")
    tol = 1e-6 if suffix != ".svl" else 0.5 / labels.SVL_RATE_HZ
    assert len(after) == 60 and np.allclose(after.times_s, before.times_s, atol=tol, rtol=0)
    assert after.beat_in_bar.tolist() == before.beat_in_bar.tolist()


def test_beats_corrected_in_audacity_become_the_corrected_grid(demo, tmp_path):
    out = tmp_path / "beats.txt"
    run("export-beats", demo.root, "demo-waltz", "-o", out)
    lines = out.read_text().splitlines()
    # The annotator deletes the first beat (a pickup), moves beat 5 by 40 ms and adds a point label
    # without text at the end, as Audacity writes them.
    del lines[0]
    t, _, lab = lines[4].split("\t")
    lines[4] = f"{float(t) + 0.04:.6f}\t{float(t) + 0.04:.6f}\t{lab}"
    lines.append("40.000000\t40.000000\t")
    out.write_text("\n".join(lines) + "\n")
    r = run("import-beats", demo.root, "demo-waltz", out)
    assert "corrected grid of 60 beats" in r.stdout and "60 beats before" in r.stdout
    _, g = load_grid(demo, "demo-waltz", "corrected")
    assert g.times_s[0] == pytest.approx(0.5 + 2 / 3) and g.times_s[4] == pytest.approx(0.5 + 5 * 2 / 3 + 0.04)
    assert g.times_s[-1] == 40.0
    # bars count on from the first numbered beat ('2'), so the added beat gets its place in the bar
    assert g.beat_in_bar[:4].tolist() == [2, 3, 1, 2] and g.beat_in_bar[-1] == (2 + 59 - 1) % 3 + 1


def test_a_malformed_label_file_names_the_file_and_line(demo, tmp_path):
    bad = tmp_path / "beats.txt"
    bad.write_text("0.5\t0.5\t1\nhalf past\t1.0\t2\n")
    r = run("import-beats", demo.root, "demo-waltz", bad, ok=2)
    assert f"{bad}: line 2: start 'half past' is not a number of seconds" in r.stderr
    _, g = load_grid(demo, "demo-waltz")
    assert len(g) == 60  # nothing written


# -- steps: label tracks and ELAN -------------------------------------------------------------


@pytest.mark.parametrize("suffix", [".txt", ".csv", ".svl", ".eaf"])
def test_steps_round_trip_as_a_revision_by_the_annotator(demo, tmp_path, suffix):
    out = tmp_path / f"steps{suffix}"
    run("export-steps", demo.root, "DEMO_W_1", "-o", out)
    r = run("import-steps", demo.root, "DEMO_W_1", out, "--annotator", "Ana Ruiz")
    assert "revision 2 by Ana Ruiz, 12 steps (42 beats)" in r.stdout
    assert specs(demo, "DEMO_W_1") == WALTZ_STEPS
    h = history(demo, "DEMO_W_1")
    assert h["annotator"].tolist() == ["demo", "Ana Ruiz"] and h["status"].tolist()[-1] == "draft"
    assert h["comment"].iloc[-1] == f"imported from {out}"


def test_steps_edited_in_audacity_snap_to_beats_and_waits_fill_gaps(demo, tmp_path):
    out = tmp_path / "steps.txt"
    run("export-steps", demo.root, "DEMO_W_1", "-o", out)
    rows = [line.split("\t") for line in out.read_text().splitlines()]
    # Drop the three NIL waits (the first figure stays where it was) and replace W-4-1 (3 beats) by
    # W-2-1 (a figure of the library) with its end dragged 0.2 s early (under half a beat: still 3 beats).
    rows = rows[3:]
    k = next(i for i, r in enumerate(rows) if r[2] == "W-4-1")
    rows[k] = [rows[k][0], f"{float(rows[k][1]) - 0.2:.6f}", "W-2-1"]
    out.write_text("".join("\t".join(r) + "\n" for r in rows))
    run("import-steps", demo.root, "DEMO_W_1", out, "--annotator", "Ana")
    want = [(c, n) for c, n in WALTZ_STEPS]
    want[7] = ("W-2-1", 3)
    assert specs(demo, "DEMO_W_1") == want  # the removed waits come back: the first figure still starts at dance beat 3


def test_overlapping_steps_are_refused_with_the_segment(demo):
    grid = dance_on_grid(demo, "DEMO_W_1").grid
    segs = [Segment(0.5, 2.5, "W-0-1"), Segment(1.9, 3.0, "W-1-1")]
    with pytest.raises(
        DatasetError,
        match=r"f.txt: segment 2 \('W-1-1' at 1.900-3.000 s\) overlaps the step before it, which ends at dance beat 3",
    ):
        specs_from_segments(segs, grid.times_s, 0, "f.txt")
    with pytest.raises(DatasetError, match="segment 1 .* lasts less than half a beat"):
        specs_from_segments([Segment(0.5, 0.7, "W-0-1")], grid.times_s, 0, "f.txt")


def test_elan_file_links_the_media_and_carries_both_tiers(demo, tmp_path):
    out = tmp_path / "d.eaf"
    run("export-steps", demo.root, "DEMO_W_1", "-o", out)
    root = ET.parse(out).getroot()
    media = root.find("./HEADER/MEDIA_DESCRIPTOR")
    audio = demo.read("tracks").set_index("track_id").loc["demo-waltz", "path"]
    assert media.get("MEDIA_URL").startswith("file:///") and media.get("MEDIA_URL").endswith(audio)
    assert media.get("RELATIVE_MEDIA_URL").endswith(audio) and media.get("MIME_TYPE") == "audio/x-wav"
    tiers = {t.get("TIER_ID"): t for t in root.findall("TIER")}
    assert set(tiers) == {"CAU steps", "beats"} and tiers["CAU steps"].get("ANNOTATOR") == "demo"
    assert len(tiers["CAU steps"].findall("ANNOTATION")) == 12 and len(tiers["beats"].findall("ANNOTATION")) == 60
    # ELAN keeps milliseconds: beats come back within 1 ms, and the tier's annotator is the default author
    run("import-beats", demo.root, "demo-waltz", out)
    _, g = load_grid(demo, "demo-waltz", "corrected")
    assert len(g) == 60 and np.abs(g.times_s - (0.5 + np.arange(60) * 2 / 3)).max() <= 0.0005
    r = run("import-steps", demo.root, "DEMO_W_1", out)
    assert "revision 2 by demo" in r.stdout and specs(demo, "DEMO_W_1") == WALTZ_STEPS


# -- JAMS and mir_eval scores ---------------------------------------------------------------------


def _set_detected(ds, track_id, times):
    with ds.transaction("detected grid for the test") as txn:
        b = txn.read("beats")
        keep = b[~((b["track_id"] == track_id) & (b["grid"] == "detected"))]
        rows = [
            Beat(track_id=track_id, grid="detected", beat_index=i, time_s=float(t), bar_index=None, beat_in_bar=None)
            for i, t in enumerate(times)
        ]
        txn.write("beats", pd.concat([keep, frame_from_records("beats", rows)], ignore_index=True))


def test_jams_holds_both_grids_and_brings_back_the_corrected(demo, tmp_path):
    _set_detected(demo, "demo-chacha", 0.25 + 0.5 * np.arange(60) + 0.03)
    out = tmp_path / "c.jams"
    r = run("export-beats", demo.root, "demo-chacha", "-o", out)
    assert "detected (60 beats) and corrected (60 beats)" in r.stdout
    doc = json.loads(out.read_text())
    anns = {a["annotation_metadata"]["data_source"]: a for a in doc["annotations"]}
    assert set(anns) == {"detected", "corrected"} and all(a["namespace"] == "beat" for a in anns.values())
    assert doc["file_metadata"]["duration"] == 30.0
    first = anns["corrected"]["data"][0]
    assert (first["time"], first["duration"], first["value"]) == (0.25, 0.0, 1)
    assert anns["detected"]["data"][0]["value"] is None  # bars unknown on that grid
    with demo.transaction("drop the corrected grid") as txn:
        b = txn.read("beats")
        txn.write("beats", b[~((b["track_id"] == "demo-chacha") & (b["grid"] == "corrected"))])
    run("import-beats", demo.root, "demo-chacha", out)  # the file's corrected annotation
    _, g = load_grid(demo, "demo-chacha", "corrected")
    assert np.allclose(g.times_s, 0.25 + 0.5 * np.arange(60)) and g.beat_in_bar[:5].tolist() == [1, 2, 3, 4, 1]


@pytest.mark.parametrize(
    "detected, f, cmlt, amlt",
    [
        (0.25 + 0.5 * np.arange(60) + 0.03, 1.0, 1.0, 1.0),  # 30 ms late: within every tolerance
        # double tempo: half the 100 estimated beats (5.0 ... 29.75) are extra, F = 2 * 0.5 * 1 / 1.5; at double
        # tempo the reference has 99 beats (5.25 ... 29.75), all in one run, and mir_eval divides by the longer list: 99
        # / 100
        (0.25 + 0.25 * np.arange(119), 2 / 3, 0.0, 0.99),
        # off-beat: no beat within 70 ms, F = 0; the reference's off-beats (midpoints 5.5 ... 29.5) are 49 beats, all
        # matched, over the 50 estimated beats (5.0 ... 29.5): AMLt 49 / 50
        (0.5 + 0.5 * np.arange(59), 0.0, 0.0, 0.98),
    ],
)
def test_grid_score_prints_mir_eval_figures(demo, detected, f, cmlt, amlt):
    _set_detected(demo, "demo-chacha", detected)
    r = run("grid", demo.root, "demo-chacha", "score", "--format", "json")
    got = json.loads(r.stdout)
    assert (round(got["f_measure"], 4), round(got["cmlt"], 4), round(got["amlt"], 4)) == (round(f, 4), cmlt, amlt)
    assert got["n_reference"] == 50  # beats from 5 s on: 5.25 ... 29.75
    assert "beats before 5 s trimmed" in got["signature"]
    text = run("grid", demo.root, "demo-chacha", "score").stdout
    assert re.match(rf"demo-chacha: F-measure {f:.3f}  CMLt {cmlt:.3f}  AMLt {amlt:.3f}", text)


def test_grid_score_without_a_detected_grid_is_unusable_input(demo):
    r = run("grid", demo.root, "demo-chacha", "score", ok=2)
    assert "has no detected grid" in r.stderr


# -- Label Studio ---------------------------------------------------------------------------------


def _complete(task, task_id, annotations):
    t = dict(task, id=task_id)
    t["annotations"] = [
        {"id": aid, "completed_by": who, "was_cancelled": False, "result": result} for aid, who, result in annotations
    ]
    return t


def test_label_studio_round_trip_revisions_by_their_annotators(demo, tmp_path):
    run("export-labelstudio", demo.root, "-o", tmp_path / "ls")
    tasks = json.loads((tmp_path / "ls" / "tasks.json").read_text())
    config = ET.fromstring((tmp_path / "ls" / "config.xml").read_text())
    assert {lab.get("value") for lab in config.iter("Label")} >= {"W-0-1", "C-0-1", "NIL"}
    assert config.find("Audio").get("value") == "$audio"
    waltz = next(t for t in tasks if t["data"]["choreography_id"] == "DEMO_W_1")
    assert waltz["data"]["revision"] == 1 and waltz["data"]["audio"].startswith("/data/local-files/?d=audio/")
    pre = waltz["predictions"][0]["result"]
    assert [(r["value"]["labels"][0]) for r in pre] == [c for c, _ in WALTZ_STEPS]
    assert (pre[3]["value"]["start"], pre[3]["value"]["end"]) == (2.5, 6.5)  # W-0-1 on dance beats 3 to 9
    # Ana accepts the pre-annotation as it is; user 3 (no name in the export) relabels W-4-1.
    edited = json.loads(json.dumps(pre))
    k = next(i for i, r in enumerate(edited) if r["value"]["labels"] == ["W-4-1"])
    edited[k]["value"]["labels"] = ["W-2-1"]
    export = [
        _complete(
            waltz,
            11,
            [
                (21, {"id": 1, "email": "ana@example.org", "first_name": "Ana", "last_name": "Ruiz"}, pre),
                (22, 3, edited),
            ],
        )
    ]
    (tmp_path / "export.json").write_text(json.dumps(export))
    r = run("import-labelstudio", demo.root, tmp_path / "export.json", ok=2)
    assert "completed by Label Studio user 3" in r.stderr and "--user 3=NAME" in r.stderr
    r = run("import-labelstudio", demo.root, tmp_path / "export.json", "--user", "3=Bo Chen")
    assert "DEMO_W_1: revision 2 by Ana Ruiz" in r.stdout and "DEMO_W_1: revision 3 by Bo Chen" in r.stdout
    h = history(demo, "DEMO_W_1")
    assert h["annotator"].tolist() == ["demo", "Ana Ruiz", "Bo Chen"]
    assert h["comment"].iloc[1].startswith("label-studio task 11 annotation 21")
    want = list(WALTZ_STEPS)
    want[7] = ("W-2-1", 3)
    assert specs(demo, "DEMO_W_1") == want
    r = run("import-labelstudio", demo.root, tmp_path / "export.json", "--user", "3=Bo Chen")  # safe to re-run
    assert "0 annotations imported, 2 already imported" in r.stdout and len(history(demo, "DEMO_W_1")) == 3


def test_label_studio_import_after_someone_else_saved_is_a_conflict(demo, tmp_path):
    run("export-labelstudio", demo.root, "-o", tmp_path / "ls", "--dances", "DEMO_W_1")
    task = json.loads((tmp_path / "ls" / "tasks.json").read_text())[0]
    save_revision(demo, "DEMO_W_1", 1, [StepSpec("NIL", 1), StepSpec("W-0-1", 6)], "Carla")
    export = [_complete(task, 5, [(9, {"email": "ana@example.org"}, task["predictions"][0]["result"])])]
    (tmp_path / "export.json").write_text(json.dumps(export))
    r = run("import-labelstudio", demo.root, tmp_path / "export.json", ok=3)
    assert "task 5 shows revision 1 of DEMO_W_1, but Carla saved revision 2" in r.stderr
    assert len(history(demo, "DEMO_W_1")) == 2
