site_name: reach-envs
site_description: A benchmark for early intent prediction in human–robot collaboration
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  hooks/
theme:
  name: material
  font: false
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy
hooks:
  - docs/hooks/reach_docs.py
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 1
            members_order: source
            show_submodules: false
            merge_init_into_class: true
            separate_signature: false
            filters: ["!^_"]
markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.arithmatex:
      generic: true
extra_javascript:
  - javascripts/mathjax.js
  - assets/mathjax/tex-svg.js
extra_css:
  - stylesheets/reach.css
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Getting started: getting_started.md
  - Training with RL Baselines3 Zoo: rl_zoo.md
  - Environments: envs/index.md
  - Predictors: predictors/index.md
  - Leaderboard:
      - Submitting: leaderboard_guide.md
      - The committed board: board/LEADERBOARD.md
      - The recorded board: board/recorded/LEADERBOARD.md
      - Twins of the recordings: board/recorded_twin/LEADERBOARD.md
      - Twins, calibrated people: board/recorded_twin_calibrated/LEADERBOARD.md
      - Security of an official run: security.md
  - Data:
      - Data formats: formats.md
      - Public datasets: datasets.md
  - Results: results_*.md
  - Architecture: ARCHITECTURE.md
  - Versioning: versioning.md
  - Changelog: changelog.md
  - API reference: api/index.md
