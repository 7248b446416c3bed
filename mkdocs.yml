site_name: scenario-risk
site_description: How likely is an automated driving system to crash in a scenario, and how sure are we?
docs_dir: docs
site_dir: site
strict: true
hooks:
  - docs/hooks/cli_help.py
exclude_docs: |
  hooks/
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - search.highlight
    - content.code.copy
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
not_in_nav: |
  /benchmarks/
markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
  - pymdownx.superfences
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: null
            show_source: false
            show_root_heading: true
            heading_level: 3
            members_order: source
nav:
  - Home: index.md
  - Getting started:
      - Assess a driver: assess.md
      - Compare drivers (R157): compare.md
      - Risk per hour and km: rate.md
      - The comparison study: study.md
      - Your own controller: controller.md
      - Export critical cases: export.md
      - Command line: cli.md
  - Simulation:
      - The cut-in and batched rollouts: simulation.md
      - Scenarios and drivers (R157): scenarios.md
      - "Spec: the cut-in": scenario.md
      - "Spec: the FSM": driver.md
      - "Spec: the JRC reference code": r157.md
  - Estimation:
      - Density estimators: densities.md
      - "Spec: densities, risk, study": estimation.md
  - Data:
      - Data sets and your own data: data-sets.md
      - "Spec: formats and extraction rules": data.md
  - Validation:
      - Every validation and benchmark: validation.md
      - Right about the world: world-validation.md
      - "Importance densities in many dimensions": flow-importance.md
  - Study runs:
      - Paper preset: study-paper/report.md
      - Quick preset: study-quick/report.md
      - Quick, lead braking: study-quick-lead-braking/report.md
      - Quick, real TNO cut-ins: study-real-quick/report.md
      - Across dimensions (lead braking, d = 4 to 20): study-dims/report.md
  - API reference: api.md
  - Changelog: changelog.md
