# The documentation site: `pip install -e ".[docs]"`, then `mkdocs serve` or
# `mkdocs build --strict` (CI; a broken link or a stale generated page fails it).
site_name: hqp
site_description: Strict task hierarchies for torque-controlled surgical robot arms
docs_dir: docs
site_dir: site
strict: true
# a link to a heading that does not exist fails the strict build too
validation:
  anchors: warn
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
hooks:
  - docs/hooks.py
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            show_source: false
            show_root_heading: true
            heading_level: 2
            docstring_style: google
            members_order: source
markdown_extensions:
  - attr_list
  - tables
  - admonition
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: [.]
      check_paths: true
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts:
      - The hierarchy and its control tick: concepts/hierarchy.md
      - The two solvers and why they agree: concepts/solvers.md
      - The remote centre of motion: concepts/rcm.md
      - Constraints and fixtures: concepts/constraints.md
      - The compiled tick: concepts/compiled-tick.md
      - The simulation: concepts/simulation.md
      - Faults: concepts/faults.md
      - The code's layers: concepts/layout.md
  - How-to guides:
      - Write a task stack: howto/write-a-stack.md
      - Use the Python API: howto/python-api.md
      - Compare the solvers: howto/compare-solvers.md
      - Real-arm conditions and margins: howto/real-arm.md
      - Robustness sweeps (also on Dask): howto/sweeps.md
      - Add a task: howto/add-a-task.md
      - Add a robot: howto/add-a-robot.md
      - Embed the C++ core: howto/embed-cpp.md
      - Run on a Franka: howto/franka.md
      - Videos and the live view: howto/videos.md
  - Reference:
      - Command line: reference/cli.md
      - Scenario file: reference/yaml.md
      - Python API: reference/api.md
  - Results:
      - The paper reproduced: results/paper.md
      - Beyond the paper: results/beyond.md
      - A second robot: results/panda.md
      - Benchmarks: results/benchmarks.md
