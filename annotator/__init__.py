"""The annotator: a Streamlit app whose pages render the dataset and call :mod:`choreo.dataset` to change it.

``app``        the entry script: navigation, the person's name and autosave choice.
``screens/``   one file per page (Tracks, Annotate, Library, Agreement, Validate, Export): views only.
``state``      what the pages share: the open dataset, cached per revision, and who is working.
``session``    one tab's edit of one dance: undo history, the revision it started from, saves, conflicts.
``views/``     the Annotate page's views, one module each (edit, palette, steps, model draft, new dance, conflict,
               grid, preview, review, agreement).
``figures``    the track figure as plotly JSON (built once per dance, the steps put in per rerun), 3D framing.
``twin_charts`` that figure drawn as two charts on one time axis (music above, steps below).
``widgets``    every key the app keeps in a tab's session state, declared once with its lifetime and default.
``text``       dataset and address text escaped for Markdown and HTML, so it shows as written.
``player``     exact-start playback, playhead, beat clicks, keyboard shortcuts (JavaScript).
``synced``     music and motion on one clock (the preview player).
``preview``    which clip each step shows, as drawable joint centres.
``motion_preview`` the Preview's dance made by a motion run (clips time-warped, junctions inpainted).
``uploads``    files handed over by the browser: size-limited, checked, stored through the dataset.
``downloads``  what the Export page hands out: tables, the release layout, one dance.
``launch``     starting the server; ``gate`` the access token for non-loopback addresses.
"""
