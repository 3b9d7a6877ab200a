"""Hostile exchange files and run folders, made by Hypothesis, each run in a forked child under a memory limit.

Each case is a file (or a run folder) that a stranger might send: a valid export of the demo dataset with one part
replaced by a hostile value (a number past any track, NaN, a 5000-digit integer, ``1_0``, a label of 100,000
characters, control characters, a field of the wrong type, nesting 100,000 deep, an entity declaration, another
encoding), cut short, bit-flipped, or a special file (FIFO, device, link loop). The command a user would run on it
runs in a child forked from the test process (the toolkit already imported there, so a case costs a fork, not a
Python start), with its address space limited to what it had plus :data:`MEMORY_LIMIT_BYTES`. Outcomes:

* exit 0 (imported), or exit 2 with a message naming the file and nothing written (the dataset's manifest revision
  and its files as they were), or exit 3 for a Label Studio task older than the dance (a conflict, nothing written);
* anything else is a problem: exit 4 (an internal error, a MemoryError at the limit among them), a traceback, a
  child killed or past :data:`CASE_TIMEOUT_S`, exit 2 without the file's name, or a write on exit 2.

The figures per command: cases, exit codes seen, and the largest memory growth of one case (the child's peak
resident set above what it had when forked).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import resource
import select
import shutil
import signal
import sys
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from hypothesis import strategies as st

MEMORY_LIMIT_BYTES = 1 << 30  # the address space a case may add to what the process had when forked
CASE_TIMEOUT_S = 60.0

HOSTILE_NUMBERS = [
    "1e9", "1e12", "1e300", "1e309", "-1", "-0.5", "nan", "NaN", "inf", "-inf", "1_0", "0x10", "9" * 5000,
    "", " ", "1,5", "١٢", "1e-320", "0", "2.5", "40.0", "1e", ".", "+3", "12345678901234567890",
]  # fmt: skip
HOSTILE_LABELS = [
    "W-0-1", "NIL", "X-9-9", "C-0-1", "A" * 100_000, "\x1b[2J", "W-0-1\x00", "SOD", "", "  ", "名前", "W-1-1\r",
    "<b>&amp;</b>", "../../x", "\u202e1-0-W",
]  # fmt: skip
HOSTILE_JSON = [
    "1e300", "-1", '"x"', "null", "9" * 5000, "[]", "{}", "1.5", "true", "NaN", "Infinity", "-Infinity",
    '"\\u001b[2J\\u0000"', "[" * 100_000 + "]" * 100_000, "[" * 100_000, '"' + "A" * 100_000 + '"', "10" + "0" * 30,
    "2147483648", '{"a": ' * 5000 + "1" + "}" * 5000, "[1e300, 1e300]", '["W-0-1", "W-1-1"]', "0",
]  # fmt: skip
XML_PREFIXES = [
    "",
    '<?xml version="1.0" encoding="UTF-8"?>\n',
    '<!DOCTYPE x [<!ENTITY a "aaaaaaaaaa"><!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;">]>\n',
    '<!DOCTYPE x [<!ENTITY e SYSTEM "file:///etc/passwd">]>\n',
    '<!DOCTYPE x SYSTEM "http://127.0.0.1:9/x.dtd">\n',
]
ENCODINGS = ["utf-8", "utf-16", "utf-16-le", "utf-32", "latin-1"]


def _replace_field(line: str, sep: str, i: int, value: str) -> str:
    parts = line.split(sep)
    parts[i % len(parts)] = value
    return sep.join(parts)


def _bytes_mutation(data: bytes, how: str, k: int, byte: int) -> bytes:
    if how == "cut":
        return data[: k % (len(data) + 1)]
    if how == "flip":
        b = bytearray(data)
        if b:
            b[k % len(b)] ^= 1 << (byte % 8)
        return bytes(b)
    if how == "insert":
        return data[: k % (len(data) + 1)] + bytes([byte]) * (1 + k % 7) + data[k % (len(data) + 1) :]
    return data


@st.composite
def label_file(draw, base: str, sep: str) -> bytes:
    """An Audacity (sep TAB) or Sonic Visualiser CSV (sep ',') file: the base with lines changed."""
    lines = base.splitlines()
    for _ in range(draw(st.integers(1, 4))):
        how = draw(st.sampled_from(["number", "label", "line", "columns", "blank", "quote", "wide"]))
        i = draw(st.integers(0, max(0, len(lines) - 1)))
        if not lines:
            lines = [""]
        if how == "number":
            lines[i] = _replace_field(lines[i], sep, draw(st.integers(0, 2)), draw(st.sampled_from(HOSTILE_NUMBERS)))
        elif how == "label":
            lines[i] = _replace_field(lines[i], sep, -1, draw(st.sampled_from(HOSTILE_LABELS)))
        elif how == "line":
            lines.insert(i, draw(st.text(max_size=40)))
        elif how == "columns":
            lines[i] = sep.join(lines[i].split(sep)[: draw(st.integers(0, 5))])
        elif how == "blank":
            lines.insert(i, draw(st.sampled_from(["", "\\", "\\ 1 2", " \t ", "\r"])))
        elif how == "quote":
            lines[i] = '"' + lines[i]
        else:
            lines[i] = _replace_field(lines[i], sep, -1, "x" * draw(st.sampled_from([200 << 10, 1 << 20])))
    data = ("\n".join(lines) + "\n").encode("utf-8", "surrogatepass")
    how = draw(st.sampled_from(["none", "none", "cut", "flip", "insert"]))
    return _bytes_mutation(data, how, draw(st.integers(0, 1 << 20)), draw(st.integers(0, 255)))


def _xml_attr(text: str, attr: str, value: str, nth: int) -> str:
    key = f'{attr}="'
    at, count = -1, 0
    while True:
        nxt = text.find(key, at + 1)
        if nxt < 0:
            break
        at, count = nxt, count + 1
        if count > nth:
            break
    if at < 0:
        return text
    end = text.find('"', at + len(key))
    return text[: at + len(key)] + value.replace('"', "&quot;").replace("<", "&lt;") + text[end:]


@st.composite
def xml_file(draw, base: str, attrs: list[str]) -> bytes:
    """An .svl or .eaf file: the base with attributes, text, prolog or encoding changed."""
    text = base
    for _ in range(draw(st.integers(1, 3))):
        how = draw(st.sampled_from(["attr", "attr", "label", "prolog", "deep", "element"]))
        if how == "attr":
            text = _xml_attr(
                text, draw(st.sampled_from(attrs)), draw(st.sampled_from(HOSTILE_NUMBERS)), draw(st.integers(0, 40))
            )
        elif how == "label":
            lab = draw(st.sampled_from(HOSTILE_LABELS))
            text = (
                _xml_attr(text, "label", lab, draw(st.integers(0, 40)))
                if 'label="' in text
                else text.replace("<ANNOTATION_VALUE>W-", "<ANNOTATION_VALUE>" + lab.replace("<", "&lt;") + "W-", 1)
            )
        elif how == "prolog":
            body = text.split("?>", 1)[-1] if text.startswith("<?xml") else text
            text = draw(st.sampled_from(XML_PREFIXES)) + body.replace("<sv>", "<sv>&b;" if "&a;" in body else "<sv>")
        elif how == "deep":
            n = draw(st.sampled_from([1000, 100_000]))
            text = text.replace("</data>", "<x>" * n + "</x>" * n + "</data>", 1).replace(
                "</TIME_ORDER>", "<x>" * n + "</x>" * n + "</TIME_ORDER>", 1
            )
        else:
            text = text.replace(
                draw(st.sampled_from(["<dataset", "<TIER", "<TIME_SLOT", "<model", "<point"])), "<zz", 1
            )
    enc = draw(st.sampled_from(ENCODINGS))
    if text.startswith("<?xml"):
        text = text.replace('encoding="UTF-8"', f'encoding="{enc.upper()}"', 1)
    data = text.encode(enc, "replace")
    how = draw(st.sampled_from(["none", "none", "none", "cut", "flip"]))
    return _bytes_mutation(data, how, draw(st.integers(0, 1 << 20)), draw(st.integers(0, 255)))


def _paths(doc, prefix=()):
    """Every place in a JSON document, as a path of keys and indices (at most a few thousand)."""
    out = [prefix]
    if isinstance(doc, dict):
        for k, v in doc.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc[:8]):
            out += _paths(v, (*prefix, i))
    return out


def _set_raw(doc, path, raw: str) -> str:
    """The document as JSON text with the value at ``path`` replaced by the raw JSON text ``raw``."""
    marker = "\u0001HOSTILE\u0001"
    if not path:
        return raw
    d = json.loads(json.dumps(doc))
    target = d
    for p in path[:-1]:
        target = target[p]
    target[path[-1]] = marker
    return json.dumps(d).replace(json.dumps(marker), raw, 1)


@st.composite
def json_file(draw, base_doc) -> bytes:
    """A JSON file (JAMS, a Label Studio export, a run.json): the base with one value replaced, or bytes changed."""
    paths = _paths(base_doc)
    how = draw(st.sampled_from(["value", "value", "value", "drop", "bytes"]))
    if how == "drop":
        path = draw(st.sampled_from([p for p in paths if p] or [()]))
        d = json.loads(json.dumps(base_doc))
        target = d
        for p in path[:-1]:
            target = target[p]
        if path:
            del target[path[-1]]
        return json.dumps(d).encode()
    text = _set_raw(base_doc, draw(st.sampled_from(paths)), draw(st.sampled_from(HOSTILE_JSON)))
    data = text.encode()
    if how == "bytes":
        data = _bytes_mutation(
            data,
            draw(st.sampled_from(["cut", "flip", "insert"])),
            draw(st.integers(0, 1 << 20)),
            draw(st.integers(0, 255)),
        )
    return data


# -- running a case ------------------------------------------------------------------------------------------------


def _status_kb(key: str) -> int:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(key + ":"):
                return int(line.split()[1])
    return 0


def _child(argv: list[str], w: int) -> None:
    if "torch" in sys.modules:
        # The parent (a test worker) may have run torch with its thread pool; a pool does not survive fork, and the
        # child's first parallel region would wait forever on threads it does not have. One thread runs inline.
        sys.modules["torch"].set_num_threads(1)
    from choreo.cli import main

    rss0 = _status_kb("VmRSS") * 1024
    vm = _status_kb("VmSize") * 1024
    resource.setrlimit(resource.RLIMIT_AS, (vm + MEMORY_LIMIT_BYTES, vm + MEMORY_LIMIT_BYTES))
    out, err = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            rc = main(argv)
    except BaseException as exc:  # main returns codes; anything escaping it is a problem to report
        rc, err = 98, io.StringIO(f"escaped main: {type(exc).__name__}: {str(exc)[:300]}")
    grown = _status_kb("VmHWM") * 1024 - rss0
    msg = json.dumps({"rc": rc, "err": err.getvalue()[-3000:], "out": out.getvalue()[-3000:], "grown": grown})
    os.write(w, msg.encode("utf-8", "replace"))


def run_case(argv: list[str], timeout_s: float = CASE_TIMEOUT_S) -> dict:
    """``choreo ARGV`` in a forked child under the memory limit: rc, err, out and the bytes its peak grew by."""
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: never returns into the test runner
        os.close(r)
        try:
            _child(argv, w)
        finally:
            os._exit(0)
    os.close(w)
    chunks, deadline = [], time.monotonic() + timeout_s
    while True:
        left = deadline - time.monotonic()
        ready, _, _ = select.select([r], [], [], max(0.0, left))
        if not ready:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            os.close(r)
            return {"rc": "hang", "err": "", "out": "", "grown": 0}
        b = os.read(r, 1 << 16)
        if not b:
            break
        chunks.append(b)
    os.close(r)
    _, status = os.waitpid(pid, 0)
    if not chunks:
        return {"rc": f"died ({status})", "err": "", "out": "", "grown": 0}
    return json.loads(b"".join(chunks).decode("utf-8", "replace"))


def snapshot(root: Path) -> dict[str, tuple[int, int]]:
    """Every file under ``root`` (the lock file aside) with its size and modification time."""
    out = {}
    for p in sorted(root.rglob("*")):
        if p.name == ".dataset.lock" or not p.is_file():
            continue
        st_ = p.stat()
        out[str(p.relative_to(root))] = (st_.st_size, st_.st_mtime_ns)
    return out


@dataclass
class Figures:
    cases: Counter = field(default_factory=Counter)  # per command
    codes: dict[str, Counter] = field(default_factory=dict)
    grown: dict[str, int] = field(default_factory=dict)  # the largest growth of one case [bytes]
    problems: list[str] = field(default_factory=list)
    seconds: float = 0.0

    def add(self, what: str, res: dict, named: list[str], wrote: list[str], conflict_ok: bool = False) -> None:
        rc = res["rc"]
        self.cases[what] += 1
        self.codes.setdefault(what, Counter())[str(rc)] += 1
        self.grown[what] = max(self.grown.get(what, 0), int(res.get("grown") or 0))
        err = res["err"]
        why = None
        if rc not in (0, 2) and not (conflict_ok and rc == 3 and "conflict" in err):
            why = f"exit {rc}"
        elif "Traceback" in err:
            why = "a traceback"
        elif rc == 2 and not any(n in err for n in named):
            why = "exit 2 without naming the file"
        elif rc in (2, 3) and wrote:
            why = f"exit {rc} wrote {wrote[:3]}"
        if why:
            self.problems.append(f"{what}: {why}: {err[-400:]!r}")

    def lines(self) -> list[str]:
        out = []
        for what in sorted(self.cases):
            codes = ", ".join(f"{k}: {v}" for k, v in sorted(self.codes[what].items()))
            out.append(f"{what}: {self.cases[what]} cases, exit codes {{{codes}}}, largest growth "
                       f"{self.grown[what] / 2**20:.1f} MiB")  # fmt: skip
        out.append(f"{sum(self.cases.values())} cases in {self.seconds:.0f} s, {len(self.problems)} problems")
        return out


def reset_dataset(template: Path, root: Path) -> None:
    if root.exists():
        shutil.rmtree(root)
    shutil.copytree(template, root)
