"""A study's rating page: a rater gives a name and consent, then rates each trial on the paper's three scales.

The rater sees trials in the order of their session (drawn once, kept in the study folder), a
song's dances by letter only, and can replay each one or see the song's other dances beside it.
Each submitted trial's ratings are stored at once by the study layer
(:func:`choreo.baselines.study.io.append_ratings`): a closed tab loses nothing, and the same name
resumes where it left off.
"""

import sys
from pathlib import Path

import streamlit as st

from choreo.baselines.study.design import SCALES, SCORE_MAX, SCORE_MIN, Rating
from choreo.baselines.study.io import StudyError, append_ratings, read_ratings, read_study, start_session, video_path

FOLDER = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(".")
CONSENT = (
    "I agree to take part: I will watch short dances with music and rate them. My ratings are stored under the name "
    "I give, with the time, for this study's analysis."
)


@st.cache_resource
def _study(folder: str, mtime: float):
    return read_study(Path(folder))


def study():
    path = FOLDER / "study.json"
    return _study(str(FOLDER), path.stat().st_mtime if path.exists() else 0.0)


def sign_in(s) -> None:
    st.title(f"Study: {s.name}")
    st.write(
        f"You will see {len(s.songs)} songs, each danced {len(s.trials) // max(len(s.songs), 1)} ways, one dance at "
        f"a time, and rate each dance from {SCORE_MIN} to {SCORE_MAX} on three questions. The dances are shown by "
        "letter only; the order is drawn for you."
    )
    with st.form("consent"):
        name = st.text_input("Your name (use the same one to continue later)")
        agree = st.checkbox(CONSENT)
        if st.form_submit_button("Start"):
            if not name.strip():
                st.error("Give a name.")
            elif not agree:
                st.error("Tick the box to take part.")
            else:
                st.session_state["study_session"] = start_session(FOLDER, s, name)
                st.rerun()


def rate(s, session) -> None:
    done = {(r.trial, r.scale) for r in read_ratings(FOLDER, s) if r.rater == session.rater}
    todo = [t for t in session.order if any((t, sc.name) not in done for sc in SCALES)]
    n_done = len(session.order) - len(todo)
    st.progress(n_done / len(session.order), text=f"{session.rater}: {n_done} of {len(session.order)} dances rated")
    if not todo:
        st.success("All dances rated. Thank you! You can close this tab.")
        return
    trial = s.trial(todo[0])
    song_no = [s.trial(t).song for t in session.order]
    song_no = list(dict.fromkeys(song_no)).index(trial.song) + 1
    st.header(f"Song {song_no} of {len(s.songs)}, dance {trial.blind}")
    st.caption(f"dance {n_done + 1} of {len(session.order)} · {trial.trial}")
    beside = st.toggle("Show this song's other dances beside it", key="beside")
    replays = st.session_state.setdefault("replays", 0)
    if beside:
        others = s.trials_of(trial.song)
        for col, t in zip(st.columns(len(others)), others):
            col.markdown(f"**dance {t.blind}**" + (" (rate this one)" if t.trial == trial.trial else ""))
            col.video(str(video_path(FOLDER, t)))
        form_box = st.container()
    else:
        left, form_box = st.columns([3, 2], gap="large")
        with left:  # a replay mounts a new player (its description counts the plays), which starts at once
            st.video(
                str(video_path(FOLDER, trial)), autoplay=replays > 0, alt=f"dance {trial.blind}, play {replays + 1}"
            )
            if st.button("Replay from the start"):
                st.session_state["replays"] = replays + 1
                st.rerun()
    with form_box:
        questions(s, session, trial, done)


def questions(s, session, trial, done) -> None:
    """The three scales of the trial not yet rated; on submit their ratings are stored, then the next trial."""
    st.write(f"Rate dance {trial.blind} from {SCORE_MIN} (not at all) to {SCORE_MAX} (fully):")
    with st.form(f"rate-{trial.trial}", clear_on_submit=True):
        scores = {}
        for sc in SCALES:
            if (trial.trial, sc.name) in done:
                continue
            scores[sc.name] = st.radio(
                f"{sc.label}: {sc.question}",
                list(range(SCORE_MIN, SCORE_MAX + 1)),
                index=None,
                horizontal=True,
                key=f"{trial.trial}-{sc.name}",
            )
        if st.form_submit_button("Submit and go on"):
            missing = [name for name, v in scores.items() if v is None]
            if missing:
                st.error(f"Rate every question ({', '.join(missing)} is missing).")
                return
            ratings = [Rating(rater=session.rater, trial=trial.trial, scale=k, score=int(v)) for k, v in scores.items()]
            try:
                append_ratings(FOLDER, s, ratings)
            except StudyError as exc:
                st.error(str(exc))
                return
            st.rerun()


try:
    the_study = study()
except StudyError as exc:
    st.error(str(exc))
    st.stop()
session = st.session_state.get("study_session")
if session is None:
    sign_in(the_study)
else:
    rate(the_study, session)
