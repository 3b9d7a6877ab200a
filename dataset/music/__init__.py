"""Music: features, beat grids, and where a dance sits on them.

``extract``    madmom features of one recording: chroma, beat/onset/downbeat activations, beats and bars.
``pipeline``   features over a dataset (parallel, cached, resumable) and the beat grids it stores.
``grid``       the beat grid and its corrections (pure).
``placement``  which grid applies, the beat nearest a time, beat times past the grid's end.
``align``      how well a dance's steps fit its grid (the validator's ``align.*`` findings).
``figure``     the track figure (plotly): envelope, activations, beats, chroma, steps.
``audio``      a track's audio read for display and playback (I/O layer).
"""
