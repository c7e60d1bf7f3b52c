site_name: fimrs
site_description: >-
  Information-aware planning: NMPC with a Fisher-information cost, a UKF for mass and
  inertia, and the closed loop between them
repo_name: fimrs
docs_dir: docs
exclude_docs: |
  /_ext/
strict: true
watch:
  - README.md
  - python/fimrs

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

nav:
  - Guide:
      - Overview: index.md
      - Conventions: conventions.md
      - Your own robot: own-robot.md
      - Faults: faults.md
      - Plants and events: events.md
      - The method: method.md
      - Results: results.md
      - Performance and layout: performance.md
  - Scenario format: scenarios.md
  - Reports:
      - paper-6dof: compare/report.md
      - paper-3dof: compare-3dof/report.md
  - API reference:
      - fimrs: api/index.md
      - Models: api/models.md
      - Information: api/information.md
      - CasadiModel: api/casadi_model.md
      - NMPC, Plan, Status: api/nmpc.md
      - gamma: api/gamma.md
      - reference (IPOPT): api/reference.md
      - UKF, ChangeDetector: api/ukf.md
      - Scenarios: api/scenario.md
      - sim, SimResult: api/sim.md
      - plant: api/plant.md
      - faults: api/faults.md
      - events: api/events.md
      - inertia: api/inertia.md
      - metrics: api/metrics.md
      - campaign: api/campaign.md
      - plots: api/plots.md
      - Rust core: api/core.md

hooks:
  - docs/_ext/mkdocs_hooks.py

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [python]
          options:
            allow_inspection: false
            docstring_style: numpy
            docstring_section_style: table
            extensions:
              - docs/_ext/griffe_roles.py:StubOverloads
              - docs/_ext/griffe_roles.py:SphinxRoles
              - docs/_ext/griffe_roles.py:NewAsInit
            filters: public
            heading_level: 2
            members_order: source
            merge_init_into_class: true
            separate_signature: true
            show_root_heading: true
            show_root_full_path: true
            show_signature_annotations: true
            show_source: false
            show_symbol_type_heading: true
            show_if_no_docstring: false
