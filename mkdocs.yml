site_name: gpdmp
site_description: Robot reaching by Gaussian process regression of dynamic movement primitives, with active stereo vision
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy
    - search.highlight
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
not_in_nav: |
  /results/
hooks:
  - docs/hooks.py
exclude_docs: |
  hooks.py
  images/*.py
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2
            merge_init_into_class: true
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - User guide:
      - Your own arm: arms.md
      - Your arm's experiment: arm-experiment.md
      - Data import: data.md
      - The movement database: database.md
      - The fleet database: fleet.md
      - Many demonstrations (sparse GP): scaling.md
      - Safety: safety.md
      - Vision: vision.md
      - Orientation and uncertainty: orientation.md
      - The viewer (Rerun): viz.md
      - DMPs: dmp.md
      - Gaussian processes: gp.md
      - The HOAP-3 and the robot interface: robot.md
      - Teaching: teaching.md
      - The reaching skill: skill.md
      - Evaluation: evaluation.md
      - The simulator: simulator.md
      - Reaching at 120 Hz: reaching.md
  - Paper comparison:
      - The experiment beside the paper: paper.md
      - Honest figures: honest-figures.md
  - Benchmarks:
      - benchmarks/index.md
      - DMP: benchmarks/dmp.md
      - GP: benchmarks/gp.md
      - Reach controller: benchmarks/reaching.md
      - Simulator: benchmarks/simulator.md
      - Database: benchmarks/database.md
      - Teaching: benchmarks/teaching.md
      - Skill: benchmarks/skill.md
      - Evaluation: benchmarks/evaluation.md
      - Vision: benchmarks/vision.md
  - API reference:
      - api/index.md
      - Core: api/core.md
      - Learning: api/learning.md
      - Robot: api/robot.md
      - Perception: api/perception.md
      - Teach: api/teach.md
      - Formats: api/formats.md
      - Reach: api/reach.md
      - Sim: api/sim.md
      - Apps: api/apps.md
      - Errors: api/errors.md
  - Developer guide:
      - Layers and recipes: developing.md
  - Changelog: changelog.md
  - License: license.md
