"""Exchange files from strangers: each hostile case ends in exit 2 with a message naming the file and the record,
and nothing is stored; the cases that were internal errors or memory blow-ups are here by name."""

from __future__ import annotations

import json

import pytest
from inprocess import run_cli

from choreo.dataset.choreography import history
from choreo.dataset.exchange.checks import seconds, short
from choreo.dataset.store import Dataset, DatasetError


def _ls_export(demo, tmp_path, **edit):
    """A Label Studio export of DEMO_W_1 completed by Ana, with the given changes to its task, annotation or region."""
    run_cli("export-labelstudio", demo.root, "-o", tmp_path / "ls", "--dances", "DEMO_W_1")
    task = json.loads((tmp_path / "ls" / "tasks.json").read_text())[0]
    result = json.loads(json.dumps(task["predictions"][0]["result"]))
    ann = {"id": 7, "completed_by": {"email": "ana@example.org"}, "was_cancelled": False, "result": result}
    task = dict(task, id=3, annotations=[ann])
    for key, value in edit.items():
        where, _, field = key.partition("__")
        target = {"task": task, "data": task["data"], "ann": ann, "value": result[3]["value"]}[where]
        target[field] = value
    return [task]


def _write(tmp_path, name, content):
    p = tmp_path / name
    if isinstance(content, bytes):
        p.write_bytes(content)
    else:
        p.write_text(content)
    return p


JAMS_META = '"file_metadata": {"duration": 1, "title": "", "artist": "", "release": "", "identifiers": {}, ' + (
    '"jams_version": "0.3.4"}, "sandbox": {}'
)
OBS = '{"time": %s, "duration": 0, "value": %s, "confidence": null}'
LATE_JAMS = '{"annotations": [{"namespace": "beat", "data": [%s, %s]}], %s}' % (
    OBS % (0.5, 1),
    OBS % ("1e300", 2),
    JAMS_META,
)
SLOTLESS_EAF = (
    '<ANNOTATION_DOCUMENT><TIME_ORDER/><TIER TIER_ID="CAU steps"><ANNOTATION><ALIGNABLE_ANNOTATION '
    'TIME_SLOT_REF1="ts1" TIME_SLOT_REF2="ts2"><ANNOTATION_VALUE>W-0-1</ANNOTATION_VALUE></ALIGNABLE_ANNOTATION>'
    "</ANNOTATION></TIER></ANNOTATION_DOCUMENT>"
)
ENTITY_EAF = (
    '<?xml version="1.0" encoding="%s"?><!DOCTYPE x [<!ENTITY a %s>]><ANNOTATION_DOCUMENT>&a;</ANNOTATION_DOCUMENT>'
)
HUGE_FRAME_SVL = '<sv><data><model sampleRate="44100"/><dataset><point frame="%s"/></dataset></data></sv>' % (
    "9" * 4000
)
ONE_BEAT_JAMS = '{"file_metadata": {"duration": 40}, "annotations": [{"namespace": "beat", "data": [{"time": %s}]}]}'

# (command, file name, content, what the message says)
CASES = [
    ("steps", "huge_end.txt", "0.5\t1e9\tNIL\n", r"1: its end at 1e\+09 s is after the audio ends \(track demo"),
    ("steps", "huge_duration.csv", "0.5,0,1e12,W-0-1\n", r"segment 1: its end at 1e\+12 s is after the audio ends"),
    ("steps", "underscore.txt", "0.5\t1_0\tW-0-1\n", "line 1: end '1_0' is not a number of seconds"),
    ("steps", "digits.txt", "9" * 5000 + "\t1\tW-0-1\n", r"line 1: start '9999.*\(5000 characters\) is not a number"),
    ("steps", "nan.txt", "nan\t1\tW-0-1\n", "line 1: start 'nan' is not a number of seconds"),
    (
        "steps",
        "unknown.txt",
        "0.5\t2.5\tW-0-1\n2.5\t4.5\tX-9-9\n",
        r"1 label\(s\) not in the CAU library of .* W: 'X-9-9'",
    ),
    (
        "steps",
        "long_label.txt",
        "0.5\t2.5\t" + "A" * 100_000 + "\n",
        r"label 'AAAA.*\(100000 characters\) is not a label",
    ),
    ("steps", "wide_field.csv", "0.5,0,2," + "x" * (200 << 10) + "\n", "line 1: not a CSV row a label layer has"),
    ("steps", "nul.csv", "0.5,0,2,W-0-1\x00\n", "label .* is not a label|not a CSV row"),
    ("beats", "nan.jams", ONE_BEAT_JAMS % "NaN", "not valid JSON .*NaN"),
    ("beats", "inf.jams", '{"annotations": [], "file_metadata": {"duration": Infinity}}', "not valid JSON .*Infinity"),
    (
        "beats",
        "no_duration.jams",
        '{"annotations": [], "file_metadata": {"duration": null}}',
        "duration: expected number, got null \\(schemas",
    ),
    ("beats", "deep.jams", "[" * 100_000, r"not valid JSON \(nested too deeply\)|not valid JSON"),
    ("beats", "big_int.jams", ONE_BEAT_JAMS % ("9" * 5000), "not valid JSON"),
    ("beats", "types.jams", ONE_BEAT_JAMS % '"0.5"', r"annotations\[0\].data\[0\].time: expected number, got string"),
    ("beats", "late.jams", LATE_JAMS, r"beat 2: its start at 1e\+300 s is after the audio ends"),
    (
        "beats",
        "entity.svl",
        '<?xml version="1.0"?><!DOCTYPE sv [<!ENTITY a "aaaa">]><sv>&a;</sv>',
        "entity .* not accepted",
    ),
    (
        "beats",
        "frame.svl",
        '<sv><data><model sampleRate="1_0"/><dataset/></data></sv>',
        "sampleRate '1_0' is not a positive",
    ),
    (
        "beats",
        "huge_frame.svl",
        HUGE_FRAME_SVL,
        r"point 1: frame '9999.*\(4000 characters\) or duration '0' is not a whole",
    ),
    (
        "steps",
        "entity16.eaf",
        (ENTITY_EAF % ("UTF-16", '"b"')).encode("utf-16"),
        "entity .* not accepted in an ELAN file",
    ),
    ("steps", "entity8.eaf", ENTITY_EAF % ("UTF-8", 'SYSTEM "file:///etc/passwd"'), "entity .* not accepted"),
    ("steps", "noslot.eaf", SLOTLESS_EAF, "annotation 1: time slot 'ts1' has no time"),
]


@pytest.mark.parametrize("command, name, content, says", CASES, ids=[c[1] for c in CASES])
def test_hostile_exchange_file_is_refused_and_nothing_is_stored(demo, tmp_path, command, name, content, says):
    f = _write(tmp_path, name, content)
    rev = demo.manifest().revision
    if command == "steps":
        r = run_cli("import-steps", demo.root, "DEMO_W_1", f, "--annotator", "Ana")
    else:
        r = run_cli("import-beats", demo.root, "demo-waltz", f)
    assert r.returncode == 2, r.stderr
    assert str(f) in r.stderr and "Traceback" not in r.stderr
    assert __import__("re").search(says, r.stderr), r.stderr
    assert len(r.stderr) < 1000  # no 5000-digit number, no 100,000-character label
    assert Dataset.open(demo.root).manifest().revision == rev


LS_CASES = [
    ({"value__end": 1e300}, "region 4: its end at 1e\\+300 s is after the audio ends \\(track demo-waltz"),
    ({"value__labels": "W-0-1"}, r"\[0\].annotations\[0\].result\[3\].value.labels: expected array, got string"),
    ({"value__labels": ["X-1-1"]}, r"label\(s\) not in the CAU library of dance type W: 'X-1-1'"),
    ({"value__start": "0"}, r"result\[3\].value.start: expected number, got string"),
    ({"ann__result": {"a": 1}}, r"annotations\[0\].result: expected array or null, got object"),
    ({"task__annotations": "all"}, r"\[0\].annotations: expected array or null, got string"),
    ({"data__revision": "1"}, r"\[0\].data.revision: expected integer, got string"),
    ({"data__revision": 10**30}, r"data.revision: a number of more than 15 digits is above the maximum"),
    ({"data__revision": 9}, "task 3 shows revision 9 of DEMO_W_1, which has 1 revision"),
]


@pytest.mark.parametrize("edit, says", LS_CASES, ids=[next(iter(e)) + str(i) for i, (e, _) in enumerate(LS_CASES)])
def test_hostile_label_studio_export_is_refused(demo, tmp_path, edit, says):
    f = tmp_path / "export.json"
    f.write_text(json.dumps(_ls_export(demo, tmp_path, **edit)))
    rev = demo.manifest().revision
    r = run_cli("import-labelstudio", demo.root, f)
    assert r.returncode == 2, r.stdout + r.stderr
    assert str(f) in r.stderr and __import__("re").search(says, r.stderr), r.stderr
    assert Dataset.open(demo.root).manifest().revision == rev


def test_label_studio_names_lose_their_control_characters(demo, tmp_path):
    f = tmp_path / "export.json"
    who = {"first_name": "Ana\x1b[2J", "last_name": "\x00Ruiz\n"}
    f.write_text(json.dumps(_ls_export(demo, tmp_path, ann__completed_by=who)))
    r = run_cli("import-labelstudio", demo.root, f)
    assert r.returncode == 0, r.stderr
    assert history(demo, "DEMO_W_1")["annotator"].tolist() == ["demo", "Ana [2J Ruiz"]


def test_one_bad_annotation_stores_none_of_the_file(demo, tmp_path):
    tasks = _ls_export(demo, tmp_path)
    good = tasks[0]["annotations"][0]
    bad = json.loads(json.dumps(good))
    bad["id"], bad["result"][5]["value"]["labels"] = 8, ["Q-1-1"]
    tasks[0]["annotations"].append(bad)
    (tmp_path / "e.json").write_text(json.dumps(tasks))
    r = run_cli("import-labelstudio", demo.root, tmp_path / "e.json")
    assert r.returncode == 2 and "task 3 annotation 8" in r.stderr and "'Q-1-1'" in r.stderr
    assert len(history(demo, "DEMO_W_1")) == 1


def test_allow_unknown_keeps_the_labels_in_a_draft_with_a_warning(demo, tmp_path):
    f = _write(tmp_path, "u.txt", "0.5\t2.5\tW-0-1\n2.5\t4.5\tX-9-9\n")
    r = run_cli("import-steps", demo.root, "DEMO_W_1", f, "--annotator", "Ana", "--allow-unknown")
    assert r.returncode == 0, r.stderr
    assert "kept 1 label(s) the CAU library does not have (X-9-9)" in r.stderr and "ref.cau" in r.stderr
    v = run_cli("validate", demo.root, "--no-files")
    assert v.returncode == 1 and "ref.cau" in v.stdout and "X-9-9" in v.stdout


@pytest.mark.parametrize(
    "text, value",
    [("12", 12.0), ("0.5", 0.5), (".25", 0.25), ("1e-3", 0.001), (" 3 ", 3.0), ("+2", 2.0)],
)
def test_seconds_reads_plain_decimals(text, value):
    assert seconds(text, "f", "start") == value


@pytest.mark.parametrize("text", ["1_0", "nan", "inf", "-1", "0x10", "1e999", "9" * 50, "", "1,5", "１"])
def test_seconds_refuses_what_float_would_take(text):
    with pytest.raises(DatasetError, match="f: start .* not a (finite )?number of seconds"):
        seconds(text, "f", "start")


def test_short_keeps_messages_short():
    assert short(10**30) == "a number of more than 15 digits"
    assert short(10**5000) == "a number of more than 15 digits"
    assert short(1e300) == "1e+300" and short(None) == "None" and short(12) == "12"
    assert short("x" * 100) == repr("x" * 40) + "... (100 characters)"


def test_an_import_over_an_approved_dance_appends_a_draft_and_says_so(demo, tmp_path):
    out = tmp_path / "steps.txt"
    run_cli("export-steps", demo.root, "DEMO_W_1", "-o", out)
    r = run_cli("import-steps", demo.root, "DEMO_W_1", out, "--annotator", "Ana")
    assert r.returncode == 0, r.stderr
    assert (
        "warning: DEMO_W_1: revision 1 was approved; the import appends draft revision 2, so the dance is a draft "
        "again and its review starts again (revision 1 stays in the history)" in r.stderr
    )
    h = history(demo, "DEMO_W_1")
    assert h["status"].tolist() == ["approved", "draft"]
    r = run_cli("import-steps", demo.root, "DEMO_W_1", out, "--annotator", "Ana")  # a draft over a draft: no note
    assert r.returncode == 0 and "warning" not in r.stderr


def test_a_label_studio_import_over_an_approved_dance_says_so(demo, tmp_path):
    f = tmp_path / "export.json"
    f.write_text(json.dumps(_ls_export(demo, tmp_path)))
    r = run_cli("import-labelstudio", demo.root, f)
    assert r.returncode == 0, r.stderr
    assert "warning: DEMO_W_1: revision 1 was approved; the import appends draft revision 2" in r.stderr
