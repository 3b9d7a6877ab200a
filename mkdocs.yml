# The documentation site: pip install -c constraints.txt -e '.[docs]', then mkdocs serve (or mkdocs build --strict,
# which tests/test_docs.py runs). Pages are in docs/; the API reference is generated from the docstrings.
site_name: choreo-toolkit
site_description: Datasets of choreographic action units (CAUs) for music-to-dance research, after ChoreoNet.
copyright: Copyright (c) the choreo-toolkit authors, MIT licence
docs_dir: docs
site_dir: site
strict: true

exclude_docs: |
  hooks/

hooks:
  - docs/hooks/generated.py

validation:
  omitted_files: warn
  not_found: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - navigation.indexes
    - search.highlight
    - content.code.copy
    - toc.follow
  palette:
    - scheme: default
      toggle:
        icon: material/brightness-7
        name: Dark mode
    - scheme: slate
      toggle:
        icon: material/brightness-4
        name: Light mode

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      # RESULTS.md, CONTRIBUTING.md and CHANGELOG.md stay at the repository's root and are included as they are
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          # choreo/ holds a link to each layer's folder (choreo/dataset -> ../dataset, ...), so the root finds choreo.*
          paths: [.]
          options:
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_symbol_type_heading: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
            signature_crossrefs: true

nav:
  - Home: index.md
  - Install and run: install.md
  - Guides:
      - Annotating dances: guides/annotators.md
      - Keeping a dataset: guides/maintainers.md
      - Running a study: guides/studies.md
      - Accounts and roles: accounts.md
  - For researchers:
      - researchers/index.md
      - Music features and beat grids: researchers/features.md
      - Running on a cluster: researchers/cluster.md
      - CAU prediction: researchers/cau.md
      - Retraining on new annotations: researchers/retraining.md
      - Motion capture: researchers/motion-capture.md
      - Dance motion: researchers/motion.md
  - Reference:
      - Commands and exit codes: reference/commands.md
      - Dataset format: reference/dataset-format.md
      - Finding codes: reference/finding-codes.md
      - Exchange formats: reference/exchange.md
      - The ChoreoNet release: reference/choreonet-release.md
      - Results: reference/results.md
      - Code layout: reference/layout.md
  - API reference:
      - api/index.md
      - Store: api/store.md
      - Records and schemas: api/records.md
      - Time bases: api/timebase.md
      - Validation: api/validate.md
      - Editing and revisions: api/editing.md
      - Annotation and agreement: api/annotation.md
      - Accounts and roles: api/accounts.md
      - Beat grids: api/music.md
      - Exchange and the release: api/exchange.md
      - CAU models: api/cau.md
      - Motion: api/motion.md
  - Contributing: contributing.md
  - Changelog: changelog.md
