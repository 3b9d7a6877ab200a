"""Listening-and-watching studies: rating synthesized dances, after the paper's user study (Table 1).

A study is one folder: ``study.json`` (:mod:`~choreo.baselines.study.design`: the songs,
the systems under blinded labels, the trials, the hidden reference and the low anchor),
``videos/`` (one MP4 per trial, named by the trial only), ``sessions.jsonl`` (one line
per rater: consent and the order of trials shown) and ``ratings.jsonl`` (one line per
rating, appended as it is given). Modules, by layer:

``design``  the study's records, the three scales in the paper's wording, blinding and per-rater order (pure).
``io``      the only module here that touches files: the study file, sessions, ratings, CSV import.
``stats``   means with bootstrap intervals, paired differences, Krippendorff's alpha, rater screening (pure).
``report``  the statistics of a study as a table, JSON and a plotly figure, beside the paper's Table 1.
``make``    the dance of each system for each song, rendered to the trials' videos (``choreo study create``).

Conventions: a score is an integer from :data:`~choreo.baselines.study.design.SCORE_MIN` to
:data:`~choreo.baselines.study.design.SCORE_MAX` (0-5, as in the paper); a rating is one
``(rater, trial, scale, score)``; a rater rates each trial on each scale at most once.
"""
