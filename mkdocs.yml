site_name: jaxnav
site_description: >-
  A JAX engine for batch experiments on the multirobot adaptive navigation of McDonald, Kitts
  and Neumann (IEEE Access 2019)
docs_dir: docs
exclude_docs: |
  scripts/
strict: true
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - navigation.footer
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      toggle: {icon: material/brightness-7, name: Dark mode}
    - scheme: slate
      toggle: {icon: material/brightness-4, name: Light mode}

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.details

hooks:
  - docs/scripts/hooks.py

plugins:
  - search
  - gen-files:
      scripts:
        - docs/scripts/gen_reference.py
  - literate-nav:
      nav_file: SUMMARY.md
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: false
            show_root_toc_entry: false
            members_order: source
            filters: ["!^_"]
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            heading_level: 2

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - The paper's layers: paper.md
  - Configuration reference: configuration.md
  - Running experiments:
      - Sweeps, statistics and results: sweeps.md
      - Command line and your own configs: usage.md
      - Figures and tables for papers: paper-figures.md
      - Scale-out: scale-out.md
      - Reproducibility and resume: reproducibility.md
      - Finding and comparing runs: runs.md
  - Beyond the paper:
      - Controllers and adaptive size: controllers.md
      - Your own controller: own-controller.md
      - A learned controller: learned-controller.md
      - Three-robot primitives: primitives.md
      - Missions: missions.md
      - Fields from images and YAML: fields.md
      - Tuning: tuning.md
      - Calibration: calibration.md
      - Sensitivity: sensitivity.md
  - Performance: performance.md
  - Fidelity: fidelity.md
  - API reference: reference/
