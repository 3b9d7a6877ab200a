"""The Annotate page's views, one module each; they render widgets and call the dataset layer (through
:mod:`choreo.annotator.session` for edits).

``edit``        the Edit view (a fragment): figure, caption, x axis, edit buttons, playback, Submit.
``palette``     the Edit view's palette of CAUs and the 3D preview of a CAU's clip.
``steps``       the Edit view's warnings and table of steps.
``model_draft`` a trained run's draft of a span, shown in the figure and accepted step by step.
``new_dance``   the form that starts a dance on a chosen grid beat.
``conflict``    a refused save: both versions and the ways out.
``grid``        corrections to the beat grid.
``preview``     the dance as a skeleton animation on the music's clock.
``review``      review (approve, send back), the revision history, restore.
``agreement``   agreement between this track's annotators.
``signin``      the sign-in page and the sidebar's account (a dataset with accounts).
``dance``       what the views share: the dance's caption and length, the track's audio, the list of dances.
"""
