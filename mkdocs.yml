# The documentation site: `mkdocs build --strict` (CI: .ci/run), `mkdocs serve` to preview.
# docs/reference/cli.md is filled in at build time from the typer app (docs/hooks/cli_reference.py);
# docs/reference/api.md from the docstrings (mkdocstrings).
site_name: madrep
site_description: Offline representation learning for hierarchical RL from trajectory datasets
repo_name: madrep
docs_dir: docs
site_dir: site
exclude_docs: |
  hooks/
  results/src/
  results/reports/
hooks:
  - docs/hooks/cli_reference.py
extra_css:
  - stylesheets/extra.css
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      primary: indigo
markdown_extensions:
  - admonition
  - attr_list
  - def_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.inlinehilite
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            filters: ["!^_"]
            heading_level: 3
            merge_init_into_class: true
            show_signature_annotations: false
            separate_signature: true
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts:
      - MAD embeddings: concepts/mad.md
      - Distance heads: concepts/heads.md
      - Objectives and auto: concepts/objectives.md
      - Plan-Dist: concepts/plan-dist.md
      - Partitions and bottlenecks: concepts/partitions.md
      - Agents: concepts/agents.md
  - Environments: environments.md
  - Data and run directories: data.md
  - How-to:
      - Bring your own dataset: howto/own-dataset.md
      - Train on images: howto/images.md
      - Add an objective: howto/add-objective.md
      - GPU and torchrun: howto/gpu-torchrun.md
      - Stop and resume long jobs: howto/long-jobs.md
      - Reproduce a thesis figure: howto/thesis-figures.md
  - Results:
      - results/index.md
      - Embeddings: results/embeddings.md
      - Continuous states: results/continuous.md
      - Views of a state: results/views.md
      - OGBench: results/ogbench.md
      - OGBench manipulation: results/manipulation.md
      - Goal reaching: results/goal-reaching.md
      - Partitions and bottlenecks: results/partitions.md
      - HRL (ch. 6, 7): results/hrl.md
      - InvariantHRL (ch. 5): results/invariant-hrl.md
      - Thesis budgets: results/budgets.md
      - Departures from the thesis: results/departures.md
  - Reference:
      - CLI: reference/cli.md
      - Python API: reference/api.md
      - Equation index: equations.md
