"""The annotator: a Streamlit app whose pages render the dataset and call :mod:`dataset` to change it."""
