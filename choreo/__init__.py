"""The ``choreo`` command line; the library lives in ``dataset/``, the app in ``annotator/``."""
