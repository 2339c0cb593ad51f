site_name: fnftsm
site_description: Fractional-order sliding mode control of robot manipulators on Pinocchio
repo_name: fnftsm
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.superfences
  - pymdownx.details
extra_javascript: []
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            members_order: source
            separate_signature: true
            show_signature_annotations: false
nav:
  - Home: index.md
  - Conventions: conventions.md
  - Theory: theory.md
  - Robot models: robots.md
  - Fractional operators: fractional.md
  - Simulation and metrics: simulation.md
  - Reproducing the paper: reproduction.md
  - Replays: replay.md
  - HTML report: report.md
  - Studies: studies.md
  - Tune a controller for your robot: tuning.md
  - Compare fairly: compare.md
  - Task space: task_space.md
  - Command line: cli.md
  - API reference:
      - Dynamics: api/dynamics.md
      - Fractional operators: api/fractional.md
      - Control: api/control.md
      - Simulation, results, metrics: api/simulation.md
      - Figures and CLI: api/figures.md
      - Replay: api/replay.md
      - Studies: api/studies.md
      - Task space: api/task.md
      - Tuning, scenarios, registry: api/tuning.md
      - Errors: api/errors.md
  - Developer guide: develop.md
