site_name: jaxsoft
site_description: >-
  The hybrid adaptive controller for interchangeable soft robots (an offline LSTM blended with an online
  kinematics fit) as functional JAX: simulated pneumatic soft robots, sweeps, studies and the real rig.
docs_dir: docs
site_dir: build/site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - navigation.top
    - content.code.copy
    - search.suggest
  palette:
    - scheme: default
      toggle:
        icon: material/brightness-7
        name: Dark mode
    - scheme: slate
      toggle:
        icon: material/brightness-4
        name: Light mode

# the hook and the docstring-gap notes are build inputs, not pages
exclude_docs: |
  _hooks/
  __pycache__/

hooks:
  - docs/_hooks/tables.py

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.superfences

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          # static analysis only (griffe reads the sources): building the docs never imports jaxsoft
          paths: [.]
          options:
            allow_inspection: false
            docstring_style: google
            # the docstrings' own gaps (a parameter listed as "a, b:", a missing type) are tracked apart;
            # they must not break the site build while the code moves
            docstring_options:
              warnings: false
            show_root_heading: true
            show_root_full_path: true
            show_source: false
            show_bases: true
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: true
            heading_level: 3

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - How-to:
      - Reproduce the paper: how-to/reproduce.md
      - Sweep a population: how-to/sweep.md
      - Your own plant: how-to/own-plant.md
      - A rig's recording to a twin: real_robots.md
      - Interchangeability over a population: interchange.md
      - Which physics makes the LSTM necessary: memory_sweep.md
      - The rig: how-to/rig.md
  - Concepts:
      - The plants: concepts/model.md
      - The controllers: concepts/controllers.md
      - The engine: concepts/architecture.md
      - The simulation study on rods: concepts/sim-study.md
      - The adaptive hybrid: concepts/adaptive.md
      - Sweeps: concepts/sweeps.md
  - Measurements:
      - measurements/index.md
      - The reproduction: measurements/reproduction.md
      - Every controller on every robot: measurements/controllers.md
      - The adaptive hybrid: measurements/adaptive.md
      - Arms and rods: measurements/rods.md
      - Throughput and latency: measurements/benchmarks.md
      - The virtual rig: measurements/rig.md
  - API reference:
      - api/index.md
      - Plants: api/plants.md
      - Controllers: api/controllers.md
      - Closed loop: api/loop.md
      - Learning: api/learn.md
      - Recordings: api/recordings.md
      - Studies: api/studies.md
      - Errors: api/errors.md
      - hw_bridge: api/hw_bridge.md
