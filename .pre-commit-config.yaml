# The checks of .ci/run that are quick enough for every commit: `pre-commit install` once.
# Local hooks: they run the tools of the project's own environment (pip install -e ".[dev]"),
# the versions CI installs.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check
        entry: ruff check --force-exclude
        language: system
        types_or: [python, pyi]
      - id: ruff-format
        name: ruff format --check
        entry: ruff format --check --force-exclude
        language: system
        types_or: [python, pyi]
      - id: mypy
        name: mypy (the model and the engine)
        entry: mypy
        language: system
        pass_filenames: false
        types: [python]
      - id: import-contracts
        name: import contracts (lint-imports)
        entry: lint-imports
        language: system
        pass_filenames: false
        types: [python]
