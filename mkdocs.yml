site_name: otil
site_description: Imitation learning from observations with optimal transport
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features: [navigation.sections, content.code.copy]
nav:
  - Home: index.md
  - Install: install.md
  - Results: results.md
  - Concepts: concepts.md
  - "Tutorial: your own environment and demos": tutorial.md
  - User guide: guide.md
  - Command line: cli.md
  - Reproducing the paper: reproduce.md
  - Rewarders in other libraries: integrations.md
  - Demonstrations: demonstrations.md
  - Offline imitation: offline.md
  - Troubleshooting: troubleshooting.md
  - Benchmarks (development record):
      - benchmarks.md
      - Rewarder speed: benchmarks/rewarder.md
      - Labelling speed: benchmarks/labelling.md
      - Exact and GW solvers: benchmarks/exact_solvers.md
      - Training throughput: benchmarks/throughput.md
      - Pixels: benchmarks/pixels.md
      - Atari: benchmarks/atari.md
      - Experts: benchmarks/experts.md
      - State backbone (SAC): benchmarks/sac_states.md
      - Early phase from states: benchmarks/early_phase.md
      - Imitation from states: benchmarks/imitation.md
      - Imitation on DDPG: benchmarks/imitation_ddpg.md
      - How rewards rank episodes: benchmarks/ranking.md
      - Offline imitation: benchmarks/offline.md
      - "Offline imitation: history": benchmarks/offline_history.md
      - Every reward: benchmarks/rewards.md
      - "Every reward: issue 21's screen": benchmarks/rewards_issue21.md
      - Stable-Baselines3 on otil's rewards: benchmarks/sb3.md
      - Sweeps: benchmarks/sweeps.md
  - Changelog: changelog.md
  - API:
      - otil.rewards: api/rewards.md
      - otil.ot: api/ot.md
      - otil.data: api/data.md
      - otil.train: api/train.md
      - otil.envs: api/envs.md
      - otil.agents: api/agents.md
      - otil.experiments: api/experiments.md
      - otil.integrations: api/integrations.md
      - otil.offline: api/offline.md
extra_css:
  - stylesheets/extra.css
extra_javascript:
  - javascripts/mathjax.js
  - https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-mml-chtml.js
hooks:
  - docs/hooks.py
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            members_order: source
            heading_level: 2
markdown_extensions:
  - pymdownx.arithmatex:
      generic: true
  - admonition
  - tables
  - toc:
      permalink: true
exclude_docs: |
  hooks.py
  results/**/*.json
not_in_nav: |
  results/*.md
  results/**/*.md
validation:
  anchors: warn
