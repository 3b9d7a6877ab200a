"""choreo-toolkit: CAU datasets, the annotator and the ChoreoNet models, under one import namespace.

The repository keeps each layer in a top-level folder, linked into this package (choreo/dataset -> ../dataset):
``choreo.dataset`` (dataset/, the library), ``choreo.schemas`` (schemas/), ``choreo.annotator``
(annotator/, the Streamlit app), ``choreo.baselines`` (baselines/, the models). The modules here are
the ``choreo`` command line: ``cli`` (the entry point, exit codes) and one ``cli_*`` module per
command group, each a thin layer over the library.
"""
