# Lint and format on commit, with the ruff version and settings CI uses (pyproject.toml: [tool.ruff]).
# Set up once: pip install pre-commit && pre-commit install
repos:
  - repo: https://github.com/astral-sh/ruff-pre-commit
    rev: v0.17.8  # keep equal to the ruff in the venv (.venv/bin/ruff --version), which tests/test_style.py runs
    hooks:
      - id: ruff-check
        args: [--fix]
      - id: ruff-format
