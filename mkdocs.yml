site_name: curiosity-mapper
site_description: >-
  A reimplementation of curiosity-driven RL exploration of unknown apartments:
  DDPG, RBPF SLAM, distributed over Eclipse Zenoh.
docs_dir: docs
site_dir: site
strict: true
validation:
  anchors: warn
exclude_docs: |
  hooks.py
hooks:
  - docs/hooks.py

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      toggle:
        icon: material/brightness-7
        name: dark mode
    - scheme: slate
      toggle:
        icon: material/brightness-4
        name: light mode

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.details

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          # The installed layout, laid out by docs/hooks.py.
          paths: [build/docs-api]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: false
            show_root_toc_entry: false
            members_order: source
            heading_level: 2
            filters: ["!^_"]
            show_signature_annotations: true
            separate_signature: true

nav:
  - Home: index.md
  - Tutorial: tutorial.md
  - How-to:
      - Train: howto/train.md
      - Named configurations: howto/configs.md
      - Evaluate: howto/evaluate.md
      - Compare policies and planners: howto/compare.md
      - The learned explorer: howto/explorer.md
      - Serve a policy: howto/serve.md
      - Monitor a run: howto/monitor.md
      - Record episodes: howto/record.md
      - Several machines: howto/distributed.md
      - Gymnasium and SB3: howto/gymnasium.md
      - ROS 2 nodes: howto/ros2.md
  - Architecture: architecture.md
  - Results: results.md
  - Reliability: reliability.md
  - Log:
      - Experiment log: experiment-log.md
      - Options tried and removed: log/removed-options.md
      - Test suite wall time: test_suite.md
  - Reference:
      - reference/index.md
      - Interfaces: reference/common-interfaces.md
      - Configuration schema: reference/common-config.md
      - Observation spec: reference/common-spec.md
      - Wire codec: reference/common-codec.md
      - Zenoh keys: reference/common-keys.md
      - ROS 2 wire format: reference/common-ros2.md
      - The Gymnasium env: reference/actors-env.md
      - Rewards: reference/actors-rewards.md
      - Replay buffer: reference/learner-replay.md
      - Learner: reference/learner-learner.md
      - RBPF SLAM: reference/slam_service-rbpf.md
      - Evaluation: reference/evaluate.md
