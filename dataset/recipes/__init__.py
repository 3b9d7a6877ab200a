"""Foreign dataset layouts read into a dataset and written back: ``choreonet`` (the ChoreoNet release)."""
