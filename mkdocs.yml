site_name: torchrc
site_description: Reservoir computing and learned whole-body inverse kinematics for humanoid tool use, in PyTorch
repo_name: torchrc
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features: [navigation.sections, content.code.copy]
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Your robot: robots.md
  - The closed loop: closed-loop.md
  - Reservoir computing: reservoir-computing.md
  - Goal babbling: babbling.md
  - 3-D viewer: viewer.md
  - Scale out (Ray, Optuna): distributed.md
  - Threads: threads.md
  - Reproduction and results: results.md
  - Measurements:
      - Benchmarks: benchmarks.md
      - Reliability: reliability.md
      - Controller: controller.md
      - HybridIK in detail: hybrid.md
      - Against pink and pinocchio: peers.md
      - Ablation: ablation.md
      - Hyper-parameters: hyperparameters.md
      - The achievable floor: sweep_floor.md
      - The achievable floor, whole sweeps: sweep_floor_all.md
      - Reservoir performance: reservoir-performance.md
  - Architecture: architecture.md
  - Development: development.md
  - API reference: api.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          options:
            docstring_style: numpy
            show_source: false
            members_order: source
            show_root_heading: true
            show_signature_annotations: true
            separate_signature: true
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
validation:
  links:
    not_found: warn
    absolute_links: info
    unrecognized_links: info
