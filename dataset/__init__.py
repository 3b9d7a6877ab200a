"""CAU datasets: records and schemas, the on-disk store, validation, editing, and foreign formats.

Start with :mod:`dataset.timebase` (conventions), :mod:`dataset.records` (tables),
:mod:`dataset.store` (reading and safe writing) and :mod:`dataset.validate`.

One owner per question:

- the current revision of a dance, and appending revisions: :mod:`dataset.choreography`;
- which beat grid applies to a track, the beat a time snaps to, beat times past
  the grid's end: :mod:`dataset.music.placement` (how well a dance fits its grid:
  :mod:`dataset.music.align`);
- tempo from beat times, the music window, the release's frame rates: :mod:`dataset.timebase`;
- editing a step list: :mod:`dataset.editing`; saving drafts, working copies,
  submission and review: :mod:`dataset.annotation`;
- a track's audio read for display and playback: :mod:`dataset.music.audio`.
"""
