site_name: ppl_imitation
site_description: Bayesian imitation in reinforcement learning (Price & Boutilier, IJCAI 2003), a reference implementation.
site_url: ""
docs_dir: docs
site_dir: site
strict: true
validation:
  anchors: warn  # a link to a missing section fails the strict build
use_directory_urls: false

theme:
  name: material
  font: false  # system fonts: the built site loads no web fonts
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy
    - toc.follow

nav:
  - Home: index.md
  - Background:
      - The model: model.md
      - The domains: domains.md
      - The agents: agents.md
      - The protocol: protocol.md
      - The whole study: study.md
      - The command line: command_line.md
      - Reconstructed choices: reconstructed.md
  - Architecture: ARCHITECTURE.md
  - Using your own code:
      - The testing kit: testing.md
      - Gymnasium environments: environments.md
  - Results:
      - The figures: results.md
      - The paper's experiments: experiments.md
      - Beyond the paper: beyond.md
      - Validation of the posterior: validation.md
      - Speed: speed.md
      - Status: status.md
  - Notebooks:
      - notebooks/README.md
      - Gallery: gallery.md
      - notebooks/01_dirichlet_updates.ipynb
      - notebooks/02_imitation_by_hand.ipynb
      - notebooks/03_numpyro_joint_model.ipynb
      - notebooks/04_agents_in_flagworld.ipynb
      - notebooks/05_misleading_priors_nosouth.ipynb
      - validation/posterior_validation.ipynb
      - validation/on_history_check.ipynb
  - API reference:
      - inference:
          - problem: api/inference/problem.md
          - posterior: api/inference/posterior.md
          - likelihood: api/inference/likelihood.md
          - gamma: api/inference/gamma.md
          - model: api/inference/model.md
          - sparse_dirichlet: api/inference/sparse_dirichlet.md
          - testing: api/inference/testing.md
          - exact: api/inference/exact.md
          - validation_metrics: api/inference/validation_metrics.md
      - learning:
          - domains: api/learning/domains.md
          - planning: api/learning/planning.md
          - agents: api/learning/agents.md
          - world: api/learning/world.md
          - harness: api/learning/harness.md
          - environment: api/learning/environment.md
          - gym: api/learning/gym.md
      - study:
          - experiments: api/study/experiments.md
          - results: api/study/results.md
          - plots: api/study/plots.md
          - gridplot: api/study/gridplot.md
          - findings: api/study/findings.md
          - sensitivity: api/study/sensitivity.md
          - validation_reports: api/study/validation_reports.md
          - runtime: api/study/runtime.md
          - study: api/study/study.md

exclude_docs: |
  *.py
  __pycache__/

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:  # the summary tables of the figures, `--8<-- "NAME_summary.txt"`
      base_path: [docs/figures]
      check_paths: true  # a missing file fails the build

# MathJax ships with the site (javascripts/vendor/mathjax/: MathJax 3.2.2's single-file
# tex-svg.js, fonts included), so the equations render offline; no page loads a script from
# elsewhere.
extra_javascript:
  - javascripts/mathjax.js
  - javascripts/vendor/mathjax/tex-svg.js

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            docstring_options:
              warn_missing_types: false
              warn_unknown_params: false
            show_source: false
            show_root_heading: false
            members_order: source
            filters: ["!^_"]
            show_signature_annotations: true
            separate_signature: true
            heading_level: 2
  # The notebooks are committed without outputs and rendered without running them (a fast
  # build): their pages show code and text, and the key figure of each, a committed thumbnail
  # (docs/figures/notebooks/) that the first Markdown cell shows by a path relative to the
  # notebook (the plugin resolves it against the notebook's real folder); all of them are on
  # the Gallery page.
  - mkdocs-jupyter:
      notebook_dirs: {notebooks: notebooks, validation: validation}
      include: ["*.ipynb"]
      execute: false
      cache: false
      mathjax_version: 3  # it finds and reuses the MathJax of extra_javascript
      custom_mathjax_url: ../javascripts/vendor/mathjax/tex-svg.js  # (pages one folder deep)
      include_source: true
      ignore_h1_titles: false
