"""Exchange with the tools annotators already use: each format reads and writes in its own module.

``segments`` turns beat grids and dances into timed segments and back (the one place where a
segment's times become dance beats); ``labels`` (Audacity label tracks, Sonic Visualiser CSV
layers and .svl files), ``beats_jams`` (JAMS), ``elan`` (ELAN .eaf) and ``labelstudio`` (tasks
with pre-annotations, completed annotations) serialise them; ``score`` compares beat grids with
mir_eval; ``apply`` writes what was read back into a dataset, through the store.
"""
