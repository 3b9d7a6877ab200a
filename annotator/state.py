"""What the pages share: the open dataset, read through the dataset layer and cached per dataset revision, and who is
working.

Reads are cached by (dataset path, revision): any save bumps the revision, so
every page sees it at its next run, in this session or another browser's.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
import streamlit as st

from choreo.annotator import widgets
from choreo.annotator.text import plain, plain_html
from choreo.dataset.annotation import creators
from choreo.dataset.choreography import latest
from choreo.dataset.music.grid import BeatGrid
from choreo.dataset.music.pipeline import DEFAULT_BEATS_PER_BAR
from choreo.dataset.music.placement import applicable_grid_rows, grid_from_rows
from choreo.dataset.store import Dataset, DatasetError
from choreo.dataset.validate import Report, validate

if TYPE_CHECKING:
    from choreo.dataset.accounts import SessionToken


def dataset_path() -> Path:
    args = [a for a in sys.argv[1:] if not a.startswith("-")]
    if args:
        return Path(args[-1])
    from choreo.dataset.demo import ensure_demo

    return ensure_demo().root


@st.cache_data(show_spinner=False, max_entries=4)
def _tables(root: str, revision: int) -> dict[str, pd.DataFrame]:
    return Dataset.open(root).read_tables()


@st.cache_data(show_spinner="Validating...", max_entries=2)
def _report(root: str, revision: int) -> Report:
    return validate(Dataset.open(root), check_files=True, decode_audio=False)


@st.cache_resource(show_spinner=False, max_entries=4)
def _open(path: str) -> Dataset:
    return Dataset.open(path)


def dataset() -> Dataset:
    """The open dataset (opened once per server: a Dataset holds only its path; every read takes the manifest anew)."""
    return _open(str(dataset_path()))


def tables_at(root: str, revision: int) -> dict[str, pd.DataFrame]:
    return _tables(root, revision)


def revision() -> int:
    return dataset().manifest().revision


def tables() -> dict[str, pd.DataFrame]:
    ds = dataset()
    return _tables(str(ds.root), ds.manifest().revision)


def dances_on(track_id: str) -> list[str]:
    """The choreography ids of the track's dances in the dataset as it is now, sorted."""
    from choreo.dataset.choreography import latest

    ch = latest(tables()["choreographies"])
    return sorted(ch.loc[ch["track_id"].astype(str) == track_id, "choreography_id"].astype(str))


def report() -> Report:
    ds = dataset()
    return _report(str(ds.root), ds.manifest().revision)


# -- who is working ------------------------------------------------------------------------


def has_accounts() -> bool:
    """Whether the open dataset has accounts: then who works is the signed-in account, never a typed name."""
    from choreo.dataset.accounts import has_accounts as dataset_has_accounts

    return dataset_has_accounts(dataset())


def actor() -> SessionToken | None:
    """The tab's signed-in session, passed as ``actor=`` to every write (None in a dataset without accounts)."""
    return widgets.SIGNED_IN.get()


def may(action: str) -> bool:
    """Whether the person may do ``action`` (see :data:`choreo.dataset.accounts.ACTIONS`): anyone without accounts,
    else the signed-in account's role. Only hides controls: the dataset layer refuses on its own."""
    s = actor()
    if s is not None:
        return s.account.may(action)
    return not has_accounts()


def person_box() -> tuple[str, bool]:
    """The sidebar's account (a dataset with accounts) or typed name, and the autosave choice, drawn by the app on
    every page.

    The name and the choice live in this tab's session (so Annotate -> Library -> Annotate keeps them) and
    in the URL (so a reload or a shared link keeps them): ``?annotator=Ana+Ruiz&autosave=off``. With accounts the
    address names nobody: the account signed in is who works.
    """
    qp = st.query_params
    if not widgets.AUTOSAVE_ON.present:
        widgets.AUTOSAVE_ON.set(qp.get("autosave", "on") != "off")
    s = actor()
    if s is not None:
        from choreo.annotator.views.signin import account_box

        qp.pop("annotator", None)
        account_box(dataset(), s)
        return s.account.name, _autosave_box()
    if not widgets.WHO.present:
        widgets.WHO.set(qp.get("annotator", "").strip())
    # A new widget starts from the tab's copy as its default value (sent with the widget itself, so the
    # field cannot show empty while the app saves under the name); an existing one keeps its own state.
    name_default = {} if widgets.NAME_FIELD.present else {"value": widgets.WHO.get()}
    name = st.sidebar.text_input(
        "Your name",
        key=widgets.NAME_FIELD.name,
        help="Recorded on every revision you save",
        placeholder="e.g. Ana Ruiz",
        **name_default,
    ).strip()
    auto = _autosave_box()  # right below the name, as with accounts below the account
    widgets.WHO.set(name)
    if name:
        qp["annotator"] = name
        st.sidebar.caption(f"Saving as **{plain(name)}**")
    else:
        qp.pop("annotator", None)
        st.sidebar.warning("Enter your name to edit: every revision records who wrote it.")
    st.sidebar.caption(
        "No accounts: anyone at this computer can act under any name. "
        "`choreo users add DS NAME --role admin` creates the first."
    )
    return name, auto


def _autosave_box() -> bool:
    qp = st.query_params
    auto_default = {} if widgets.AUTOSAVE_FIELD.present else {"value": widgets.AUTOSAVE_ON.get()}
    auto = st.sidebar.toggle(
        "Autosave every edit",
        key=widgets.AUTOSAVE_FIELD.name,
        **auto_default,
        help="Each edit is kept at once in your working copy of the dance, so closing the tab loses nothing; "
        "the burst becomes one draft revision when you pause for a minute, switch dance or page, "
        "or press Save or Submit",
    )
    widgets.AUTOSAVE_ON.set(bool(auto))
    if auto:
        qp.pop("autosave", None)
    else:
        qp["autosave"] = "off"
    return bool(auto)


def annotator() -> str:
    """Who works: the signed-in account's name; without accounts, the name typed in the sidebar (or the address)."""
    s = actor()
    if s is not None:
        return s.account.name
    if has_accounts():
        return ""
    return str(widgets.WHO.get_or(widgets.NAME_FIELD.get())).strip()


def autosave() -> bool:
    return bool(widgets.AUTOSAVE_ON.get())


def person_params() -> dict[str, str]:
    """The URL parameters that carry the person's context to another page."""
    name = str(widgets.NAME_FIELD.get_or(widgets.WHO.get_or(st.query_params.get("annotator", "")))).strip()
    if actor() is not None:
        name = ""  # the account signed in is who works; the address names nobody
    auto = widgets.AUTOSAVE_FIELD.get_or(widgets.AUTOSAVE_ON.get_or(st.query_params.get("autosave", "on") != "off"))
    out = {"annotator": name} if name else {}
    if not auto:
        out["autosave"] = "off"
    return out


PAGE_FILES = {"annotate": "screens/annotate.py", "library": "screens/library.py", "tracks": "screens/tracks.py"}


def open_link(link: str, table_n: widgets.Slot[int]) -> None:
    """Go to ``link`` ("annotate?track=W-3&dance=D") in this tab, keeping the name and autosave choice.

    ``table_n`` is the counter naming the table the row was chosen in; bumping it
    gives the table a fresh key, so its selection does not send the user away again
    when they come back.
    """
    from urllib.parse import parse_qsl

    page, _, query = link.partition("?")
    params = dict(parse_qsl(query))
    table_n.set(table_n.get() + 1)
    if page == "annotate":
        widgets.OPEN.set(params)
    st.switch_page(PAGE_FILES[page], query_params={**params, **person_params()})


UNLOAD_GUARD_JS = """
<script>
// Installed once per tab; asks before unload while the page shows the unsaved-edits marker.
if (!window.__choreoGuard) {
  window.__choreoGuard = true;
  window.addEventListener('beforeunload', (ev) => {
    if (document.querySelector('.choreo-unsaved')) { ev.preventDefault(); ev.returnValue = ''; }
  });
}
</script>
"""


def unload_guard(unsaved: list[str]) -> None:
    """Make the browser ask before a reload or close drops edits that are not saved (page changes inside the app keep
    them)."""
    st.sidebar.html(UNLOAD_GUARD_JS, unsafe_allow_javascript=True)
    if unsaved:
        st.sidebar.html(
            '<div class="choreo-unsaved" style="font-size:0.8em;color:#b26b00">unsaved edits: '
            f"{plain_html(', '.join(unsaved))}</div>"
        )


# -- grids and features, cached per revision -----------------------------------------------


@dataclass(frozen=True)
class TrackGrid:
    which: str  # 'corrected', 'detected' or 'implied' (from an annotation, when the track has no grid yet)
    grid: BeatGrid


@st.cache_data(show_spinner=False, max_entries=64)
def _grid(root: str, revision: int, track_id: str) -> TrackGrid | None:
    t = _tables(root, revision)
    beats = t["beats"][t["beats"]["track_id"] == track_id]
    tr = t["tracks"][t["tracks"]["track_id"] == track_id]
    bpb = DEFAULT_BEATS_PER_BAR.get(str(tr.iloc[0]["dance_type"]), 4) if len(tr) else 4
    # The page places dances and draws periods: a grid of one beat has no period, so it does not apply here.
    found = applicable_grid_rows(beats, min_beats=2)
    return None if found is None else TrackGrid(found[0], grid_from_rows(found[1], bpb))


def grid(track_id: str) -> TrackGrid | None:
    ds = dataset()
    return _grid(str(ds.root), ds.manifest().revision, track_id)


def implied_grid(
    start_s: float, end_s: float | None, n_beats: int, duration_s: float, beats_per_bar: int
) -> BeatGrid | None:
    """Evenly spaced beats at the tempo an annotation implies (start, end, beat budget), over the whole track.

    Shown, never stored, while a track has no beat grid, so a dance from the release
    can still be read on the beat; extracting features replaces it with the tracker's.
    """
    if end_s is None or not end_s > start_s or n_beats < 1:
        return None
    period = (end_s - start_s) / n_beats
    first = start_s - np.floor(start_s / period) * period
    t = np.arange(first, duration_s, period)
    if t.size < 2:
        return None
    k0 = int(round((start_s - first) / period))
    bib = ((np.arange(t.size) - k0) % beats_per_bar + 1).astype(np.int64)
    return BeatGrid(t, bib, beats_per_bar)


@st.cache_data(show_spinner="Reading the audio...", max_entries=8)
def envelope(root: str, rel_path: str, sha256: str) -> np.ndarray:
    """(n,) RMS envelope at 100 fps of a track's audio (cached by content; see
    :func:`choreo.dataset.music.audio.file_envelope`)."""
    from choreo.dataset.music.audio import file_envelope

    return file_envelope(Dataset.open(root).resolve(rel_path))


@st.cache_resource(show_spinner="Preparing the audio for the player...", max_entries=8)
def player_audio(root: str, rel_path: str, sha256: str) -> tuple[bytes, str]:
    """(bytes, mime type) of a track's audio for the page's player (cached by content).

    ``st.audio`` reads and hashes its file on every run, so the app keeps the
    compressed bytes of :func:`choreo.dataset.music.audio.browser_audio` once per file.
    """
    from choreo.dataset.music.audio import browser_audio

    return browser_audio(Dataset.open(root).resolve(rel_path))


def features_version() -> str:
    """What the cached activations depend on: the features table's content, not the dataset revision (every save bumps
    that)."""
    entry = dataset().manifest().tables.get("features")
    return entry.sha256 if entry is not None else ""


def tracks_without_features() -> list[str]:
    """Tracks with audio and no activations or chroma yet (see the pipeline's function of that name)."""
    from choreo.dataset.music.pipeline import tracks_without_features as missing

    return missing(dataset())


@st.cache_data(show_spinner=False, max_entries=8)
def activations(root: str, features: str, track_id: str):
    """A track's activations, cached per version of the features table (``features``: see :func:`features_version`)."""
    from choreo.dataset.music.pipeline import load_activations

    try:
        return load_activations(Dataset.open(root), track_id)
    except DatasetError:
        return None


# -- the track overview --------------------------------------------------------------------

STATUS_ORDER = ("none", "draft", "submitted", "approved")


def track_overview() -> pd.DataFrame:
    """One row per track: type, length, tempo, dances, annotation status, findings."""
    t = tables()
    tr, ch = t["tracks"], latest(t["choreographies"])
    authors = creators(t["choreographies"])  # who created each dance, not who saved it last
    rep = report()
    errors: dict[str, int] = {}
    warnings: dict[str, int] = {}
    names = dict(zip(ch["name"].astype(str), ch["track_id"].astype(str)))
    for f in rep.findings:
        tid = f.key if f.table == "tracks" else names.get(f.key.split(" ")[0])
        if tid is None:
            continue
        bucket = errors if f.severity == "error" else warnings if f.severity == "warning" else None
        if bucket is not None:
            bucket[tid] = bucket.get(tid, 0) + 1
    rows = []
    for r in tr.itertuples():
        mine = ch[ch["track_id"] == r.track_id]
        g = grid(str(r.track_id))
        statuses = set(mine["status"].astype(str))
        # A track's status is its least advanced dance: 'approved' only when every dance is.
        status = "none" if mine.empty else min(statuses, key=STATUS_ORDER.index)
        rows.append(
            {
                "track": r.track_id,
                "type": r.dance_type,
                "title": r.title,
                "length_s": None if pd.isna(r.duration_s) else round(float(r.duration_s), 1),
                "tempo_bpm": None if g is None else round(g.grid.tempo_bpm(), 1),
                "grid": "none" if g is None else g.which,
                "dances": len(mine),
                "status": status,
                "annotators": ", ".join(sorted({authors.get(str(c), "") for c in mine["choreography_id"]})),
                "audio": "present" if isinstance(r.sha256, str) else "absent",
                "errors": errors.get(r.track_id, 0),
                "warnings": warnings.get(r.track_id, 0),
            }
        )
    return pd.DataFrame(rows)


# -- the preview's motion run --------------------------------------------------------------


@st.cache_resource(show_spinner="Loading the motion run...", max_entries=4)
def _motion_run(path: str, mtime_ns: int):
    from choreo.baselines.motion.train import load_motion_run

    return load_motion_run(Path(path))


def run_mtime_ns(path: str) -> int:
    """The newest modification time of a run's files [ns] (0 when absent): a retrained run is loaded anew."""
    from choreo.baselines.motion.io import RUN_FILE, WEIGHTS_FILE

    times = []
    for name in (RUN_FILE, WEIGHTS_FILE):
        try:
            times.append((Path(path) / name).stat().st_mtime_ns)
        except OSError:
            pass
    return max(times, default=0)


def motion_run(path: str):
    """The motion run in folder ``path`` (:func:`choreo.baselines.motion.train.load_motion_run`), loaded once per
    version of its files; raises MotionError naming the folder when it does not load."""
    return _motion_run(str(Path(path).resolve()), run_mtime_ns(path))


def lock_note(ds) -> None:
    """Before a write from a page: say so when another writer holds the dataset lock (an import, a save, features
    being stored), since the write then waits for it, up to the store's lock timeout."""
    from choreo.dataset import store

    if ds.lock_busy():
        st.info(
            f"Another writer holds the dataset lock (a save, an import or features being stored): this waits for it, "
            f"up to {store.LOCK_TIMEOUT_S:.0f} s.",
            icon=":material/hourglass_top:",
        )
