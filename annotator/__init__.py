"""The annotator: a Streamlit app whose pages render the dataset and call :mod:`choreo.dataset` to change it.

``app``        the entry script: navigation, the person's name and autosave choice.
``screens/``   one file per page (Tracks, Annotate, Library, Agreement, Validate, Export): views only.
``state``      what the pages share: the open dataset, cached per revision, and who is working.
``session``    one tab's edit of one dance: undo history, the revision it started from, saves, conflicts.
``views``      the Annotate page's views (figure, steps, grid, preview, review).
``player``     exact-start playback, playhead, beat clicks, keyboard shortcuts (JavaScript).
``synced``     music and motion on one clock (the preview player).
``preview``    which clip each step shows, as drawable joint centres.
``motion_preview`` the Preview's dance made by a motion run (clips time-warped, junctions inpainted).
``uploads``    files handed over by the browser: size-limited, checked, stored through the dataset.
``downloads``  what the Export page hands out: tables, the release layout, one dance.
``launch``     starting the server; ``gate`` the access token for non-loopback addresses.
"""
