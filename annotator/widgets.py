"""Widget memory: every key the app keeps in a tab's ``st.session_state``, declared once with its name, how long it
lasts and its default; the pages and views use these objects, never the strings.

Two lifetimes:

``TAB``     the app's own memory (no widget has the key): kept as long as the tab's session.
``WIDGET``  a widget's key. Streamlit drops it whenever a run does not draw the widget (another page, another view,
            the new-dance form). The Edit view's fields put their value back when drawn again
            (:meth:`Slot.restore` before the widget, :meth:`Slot.remember` after it), each kept ``per`` what it
            belongs to (a dance, a CAU, a dance type), so a value never applies to another one.

A :class:`Family` is a key per dance, track or clip: ``EDIT.of(cid)`` is the slot "edit:<cid>".
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Generic, TypeVar

import streamlit as st

if TYPE_CHECKING:
    from choreo.annotator.session import Edit
    from choreo.dataset.accounts import SessionToken
    from choreo.dataset.mocap.clips import ClipValues
    from choreo.dataset.music.grid import BeatGrid

T = TypeVar("T")
U = TypeVar("U")
TAB, WIDGET = "tab", "widget"


@dataclass(frozen=True)
class Slot(Generic[T]):
    """One key of the tab's session state. ``default`` is what :meth:`get` reads while the key is absent (never
    changed in place: a slot holding a list or dict is given a new one)."""

    name: str
    default: T
    lasts: str = TAB
    per: str = ""  # a WIDGET slot's kept value belongs to one of these ("dance", "cau", "dance type"); "" the tab

    def get(self) -> T:
        return st.session_state.get(self.name, self.default)

    def get_or(self, fallback: U) -> T | U:
        """The value, or ``fallback`` (not the declared default) while the key is absent."""
        return st.session_state.get(self.name, fallback)

    def set(self, value: T) -> None:
        st.session_state[self.name] = value

    def pop(self) -> T:
        return st.session_state.pop(self.name, self.default)

    def setdefault(self, value: T) -> T:
        return st.session_state.setdefault(self.name, value)

    @property
    def present(self) -> bool:
        return self.name in st.session_state

    def restore(self, default: T, scope: object = None, valid: Callable[[T], bool] = lambda v: True) -> None:
        """Give the widget a value before it is drawn, when Streamlit has none for it: the one it showed last
        (:meth:`remember`) if that was in the same ``scope`` (the dance, the CAU) and is ``valid`` now, else
        ``default``.

        Streamlit forgets a page's widgets while another page runs, and the Edit view
        is left out while another view is shown: back on it, each field would read its
        default (the CAU's beats 1, the palette its first CAU, the run steps 0), and the
        next edit would go somewhere the person did not leave it. A run that ends early
        (``st.stop``, ``st.rerun``; the new-dance form used to stop) forgets nothing, yet
        the browser drew none of these widgets: it draws them again from their defaults
        while the server keeps their values (the field reads 1 beat, the CAU placed has 8),
        so on the first run that draws them again each value is sent to the browser anew.
        """
        ss = st.session_state
        if self.name in ss:
            if EDIT_REDRAWN.get():
                ss[self.name] = ss[self.name]  # set through the Session State API: the value goes to the browser
            return
        kept = (KEPT.get() or {}).get(self.name)
        ss[self.name] = kept[1] if kept is not None and kept[0] == scope and valid(kept[1]) else default

    def remember(self, value: T, scope: object = None) -> T:
        """Keep what the widget shows now, for :meth:`restore`; returns ``value``."""
        KEPT.setdefault({})[self.name] = (scope, value)
        return value


@dataclass(frozen=True)
class Family(Generic[T]):
    """Keys ``prefix:part:...[:tail]``, one per dance, track or clip."""

    prefix: str
    default: T
    lasts: str = TAB
    tail: str = ""

    def of(self, *parts: object) -> Slot[T]:
        name = ":".join([self.prefix, *map(str, parts)] + ([self.tail] if self.tail else []))
        return Slot(name, self.default, self.lasts)

    def values(self) -> list[T]:
        """The values of every key of the family in this tab (as they stand now: a copy of the list)."""
        head = self.prefix + ":"
        return [v for k, v in list(st.session_state.items()) if str(k).startswith(head)]

    def drop(self, *parts: object) -> None:
        """Forget every key of the family that starts with ``parts``."""
        head = ":".join([self.prefix, *map(str, parts)]) + ":"
        for k in [k for k in st.session_state if str(k).startswith(head)]:
            del st.session_state[k]


# -- the widgets' own bookkeeping --------------------------------------------------------------------------------

KEPT: Slot[dict[str, tuple[Any, Any]] | None] = Slot("_kept_widgets", None)  # {widget key: (scope, value)}
EDIT_DRAWN = Slot("_edit_drawn", False)  # the Edit view's widgets were drawn by the last run (page or fragment)
EDIT_REDRAWN = Slot("_edit_redrawn", False)  # this run draws them after a run that did not


def page_run_starts() -> None:
    """Before every page runs (the app calls it): note whether the run before this one drew the Edit view, and keep
    the kept widgets' values as the browser sent them.

    A change whose own run was cut short (the x axis reruns the page; the person
    clicks Library before that run reached the widget) is in the session state
    now, and would be gone once this run, on another page, forgets the widget.
    """
    ss = st.session_state
    EDIT_REDRAWN.set(not ss.pop(EDIT_DRAWN.name, False))
    kept = KEPT.get() or {}
    for key, (scope, _) in kept.items():
        if key in ss:
            kept[key] = (scope, ss[key])


def edit_view_drawn() -> None:
    """The Edit view's widgets are drawn: a fragment's rerun after this one sends none of their values again."""
    EDIT_DRAWN.set(True)
    EDIT_REDRAWN.set(False)


# -- access (gate.py) -------------------------------------------------------------------------------------------

ACCESS = Slot("_choreo_access", False)  # the tab opened the app's address with its access token (gate.py)

# -- signing in (views/signin.py; a dataset with accounts) ------------------------------------------------------

# The tab's signed-in session, checked again (accounts.session_of) at every run of the app: None while signed out.
SIGNED_IN: Slot[SessionToken | None] = Slot("_signed_in", None)
EDITS_OF = Slot("_edits_of", "")  # the account whose edits the tab holds (another one signing in drops them)
SIGN_IN_NOTE = Slot("_sign_in_note", "")  # why the tab is on the sign-in page again (session ended, signed out)
SIGN_IN_NAME = Slot("sign_in_name", "", WIDGET)
SIGN_IN_PASSWORD = Slot("sign_in_password", "", WIDGET)

# -- the person (sidebar) ----------------------------------------------------------------------------------------

WHO = Slot("_who", "")  # the tab's copy of the name: the field's own state goes when a page runs without it
AUTOSAVE_ON = Slot("_autosave", True)
NAME_FIELD = Slot("annotator", "", WIDGET)
AUTOSAVE_FIELD = Slot("autosave", True, WIDGET)
OPEN: Slot[dict[str, str] | None] = Slot("_open", None)  # {"track", "dance"} chosen on Tracks or Validate
TRACKS_TABLE_N = Slot("_tracks_table_n", 0)  # the Tracks table's key counter: a fresh key drops its selection
FINDINGS_N = Slot("_findings_n", 0)  # the same for Validate's findings table

# -- the Annotate page -------------------------------------------------------------------------------------------

ANNOTATE_OPENED = Slot("_annotate_opened", False)  # the page ran once in this tab: a link in the URL no longer applies
ANNOTATE_LAST: Slot[dict[str, str] | None] = Slot("_annotate_last", None)  # {"track", "dance"} last shown
TRACK: Slot[str | None] = Slot("track", None, WIDGET)
DANCE: Slot[str | None] = Slot("dance", None, WIDGET)  # a choreography_id, or the new-dance entry
DANCE_NEXT: Slot[str | None] = Slot("_dance_next", None)  # the dance to show next: just created, or from a link
EDITING: Slot[str | None] = Slot("_editing", None)  # the dance the page showed last (its burst ends on a switch)
VIEW = Slot("view", "Edit", WIDGET, per="dance")
PAGE_STALE = Slot("_page_stale", False)  # an edit wrote to the dataset or met a conflict: the whole page runs again
DANCES_LISTED: Slot[dict | None] = Slot("_dances_listed", None)  # {"track", "ids", "revision"} the Dance list offers
EDIT: Family[Edit | None] = Family("edit", None)  # this tab's session.Edit of each dance
FOLLOWED_AT: Family[int | None] = Family("followed_at", None)  # per dance: the dataset revision an edit last checked

# the new-dance form
NEW_START = Slot("new_start", 0, WIDGET)  # the grid beat the new dance starts on
NEW_FIGURE = Slot("new_figure", None, WIDGET)  # the form's chart (its selection event)
NEW_NAME = Slot("new_name", "", WIDGET)  # the new dance's name
NEW_TRACES: Slot[list[str | None]] = Slot("_new_traces", [])  # that chart's trace names, for its click callback

# -- the Edit view -----------------------------------------------------------------------------------------------

TRACK_FIGURE = Slot("track_figure", None, WIDGET)  # the steps chart (its selection event)
LANE_ACK: Family[dict | None] = Family("lane_ack", None)  # per dance: the steps lane's edits applied so far
LANE_SEL: Family[list | None] = Family("lane_sel", None)  # per dance: the steps the lane has selected [first, last]
FIGURE_TRACES: Slot[list[str | None]] = Slot("_figure_traces", [])
FIGURE_NOTE = Slot("_figure_note", "")  # what the last click on the figure did
X_AXIS = Slot("x_axis", "seconds", WIDGET)
AT_BEAT = Slot("at_beat", 0, WIDGET, per="dance")  # the beat cursor [dance beats]
AT_BEAT_FOR: Slot[str | None] = Slot("_at_beat_for", None)  # the dance the cursor was put at the end of
RUN_FROM = Slot("run_from", 0, WIDGET, per="dance")  # the run of steps the buttons act on, first and last
RUN_TO = Slot("run_to", 0, WIDGET, per="dance")
MOVE_TO = Slot("move_to", 0, WIDGET, per="dance")
PLAY_FROM = Slot("play_from", "dance start", WIDGET, per="dance")
PLAY_BEAT = Slot("play_beat", 0, WIDGET, per="dance")
METRONOME = Slot("metronome", False, WIDGET)
# the palette
CAU_SEARCH = Slot("cau_search", "", WIDGET)
PALETTE_CAU: Slot[str | None] = Slot("palette_cau", None, WIDGET, per="dance type")
STEP_BEATS = Slot("step_beats", 1, WIDGET, per="cau")
BEATS_FOR: Slot[str | None] = Slot("_beats_for", None)  # the CAU whose own beats the Beats field was set to
CLICK_PLACES = Slot("click_places", False, WIDGET)
CLIP_PREVIEW = Slot("clip_preview", False, WIDGET)
# the suggestion strip
STRIP_RUN = Slot("strip_run", "", WIDGET)  # the run the strip asks, or the grammar
STRIP_END = Slot("strip_end", 0, WIDGET, per="dance")  # the span's end [dance beats]; 0: where the music ends
# the model draft
MODEL_RUN = Slot("model_run", "", WIDGET)
MODEL_FROM = Slot("model_from", 0, WIDGET, per="dance")
MODEL_TO = Slot("model_to", 1, WIDGET, per="dance")
MODEL_DRAFT: Family[dict | None] = Family("model_draft", None)  # {"settings": str, "steps": [(cau, beat, n), ...]}
MODEL_ERROR = Family("model_error", "")  # why the run gave no draft

# -- the Grid and Preview views ----------------------------------------------------------------------------------

GRID_CANDIDATE: Family[BeatGrid | None] = Family("grid_candidate", None)  # per track: the corrections so far
GRID_BASE: Family[BeatGrid | None] = Family("grid_candidate", None, tail="base")  # the grid they were made on
PREVIEW_RUN = Slot("_preview_run", "")  # the tab's choice of motion run, kept while another view is shown
PREVIEW_LEARNED = Slot("_preview_learned", True)
PREVIEW_RUN_FIELD = Slot("preview_motion_run", "", WIDGET)
PREVIEW_LEARNED_FIELD = Slot("preview_learned", True, WIDGET)

# -- Library, Tracks, Export -------------------------------------------------------------------------------------

LIB_C3D: Slot[str | None] = Slot("lib_c3d", None, WIDGET)
LIB_CLIP: Slot[str | None] = Slot("lib_clip", None, WIDGET)
LIB_CLIP_NEXT: Slot[str | None] = Slot("_lib_clip_next", None)  # the clip to show next (just saved, or new)
LIB_MSG: Slot[str | None] = Slot("_lib_msg", None)  # what the last save or delete did, shown once
CLIP_FROM_URL: Slot[str | None] = Slot("_clip_from_url", None)  # the link's clip, once opened
C3D_FROM_URL: Slot[str | None] = Slot("_c3d_from_url", None)
# per (c3d_id, clip): the clip's fields; the Beats field per (c3d_id, clip, cau)
CLIP_RANGE: Family[tuple[int, int]] = Family("clip_range", (0, 0), WIDGET)
CLIP_START = Family("clip_range", 0, WIDGET, tail="a")
CLIP_END = Family("clip_range", 0, WIDGET, tail="b")
CLIP_CAU: Family[str | None] = Family("clip_cau", None, WIDGET)
CLIP_BEATS = Family("clip_beats", 1, WIDGET)
CLIP_SEED: Family[ClipValues | None] = Family("clip_seed", None)  # the clip as its fields were filled from it

DUPLICATE_TRACK: Slot[tuple[str, str] | None] = Slot("_duplicate_track", None)  # (message, existing track)
EXTRACT: Slot[list[str] | None] = Slot("extract", None)  # tracks whose features the next run extracts
DL_TABLES: Slot[tuple[int, bytes] | None] = Slot("dl_tables", None)  # (revision, zip) prepared for download
DL_RELEASE: Slot[tuple[int, bytes] | None] = Slot("dl_release", None)
