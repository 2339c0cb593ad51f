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
  - Robot models: robots.md
  - API reference:
      - Dynamics: api/dynamics.md
      - Errors: api/errors.md
  - Developer guide: develop.md
