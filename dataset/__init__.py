"""CAU datasets: the library a script uses without Streamlit (the app in ``annotator/`` renders and calls it).

Start with :mod:`choreo.dataset.timebase` (conventions), :mod:`choreo.dataset.records` (tables),
:mod:`choreo.dataset.store` (reading and safe writing) and :mod:`choreo.dataset.validate`.

Modules, by layer:

``timebase``      time bases, beat indices and spans; tempo from beats; the music window; release frame rates.
``records``       one typed, keyword-only record per table row: the tables' single source of truth.
``schema``        JSON Schemas and Arrow schemas derived from the records.
``findings``      what the validator (and the schema check of every write) reports.
``store``         the dataset directory: the only module that reads and writes its files (atomic commits).
``media``         probing audio and C3D files (I/O layer).
``validate``      the one validation entry point, a case per finding code.
``choreography``  choreography revisions: which one is current, appending new ones.
``editing``       pure operations on a step list, undo/redo, replaying edits, diffs, inline checks.
``annotation``    what an annotator writes: new dances, drafts, working copies, submission and review.
``agreement``     how far annotators agree when several choreographed one track.
``tracks``        adding music to a dataset.
``card``          the dataset card (``README.md`` in the dataset).
``demo``          the built-in demo dataset, synthesised.
``cluster``       independent jobs on a Dask cluster.
``music/``        features (madmom), beat grids and their corrections, where a dance sits on its grid
                  (``placement``), how well it fits (``align``), the track figure, audio for display.
``mocap/``        C3D ingest, gaps, clips, the skeleton solve, kinematic beats, exports.
``exchange/``     Audacity, Sonic Visualiser, JAMS, ELAN and Label Studio files, in and out.
``recipes/``      foreign dataset layouts: the ChoreoNet release, read and written.

One owner per question:

- the current revision of a dance, and appending revisions: :mod:`choreo.dataset.choreography`;
- which beat grid applies to a track, the beat a time snaps to, beat times past
  the grid's end: :mod:`choreo.dataset.music.placement` (how well a dance fits its grid:
  :mod:`choreo.dataset.music.align`);
- tempo from beat times, the music window, the release's frame rates: :mod:`choreo.dataset.timebase`;
- editing a step list: :mod:`choreo.dataset.editing`; saving drafts, working copies,
  submission and review: :mod:`choreo.dataset.annotation`;
- a track's audio read for display and playback: :mod:`choreo.dataset.music.audio`.
"""
