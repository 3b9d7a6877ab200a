# Hooks this repository offers to others (https://pre-commit.com): a repository that keeps a choreo-toolkit dataset
# validates it before each commit. See docs/guides/maintainers.md, "The pre-commit hook".
- id: choreo-validate
  name: choreo validate
  description: Check a choreo-toolkit dataset (manifest, schemas, references, time, files); fails on error findings.
  entry: choreo validate
  language: python
  # the whole dataset is checked, whichever of its files changed: a change to one table can break a reference in another
  pass_filenames: false
  files: (^|/)(dataset\.json|tables/[^/]+\.parquet)$
  # the dataset folder; a repository whose dataset is not at its root sets args: [its-folder]
  args: [.]
