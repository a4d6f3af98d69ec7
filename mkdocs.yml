site_name: rattlejax
site_description: A differentiable, batched rattleback (celt) simulator in JAX
docs_dir: docs
site_dir: build/site
strict: true
# page.html rather than page/: links work when the built site is opened from the file system
use_directory_urls: false
exclude_docs: |
  hooks.py

hooks:
  - docs/hooks.py

theme:
  name: material
  # the system's fonts: the theme would fetch Roboto from Google Fonts, which fails offline
  font: false
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      toggle:
        icon: material/weather-night
        name: Switch to dark mode
    - scheme: slate
      toggle:
        icon: material/weather-sunny
        name: Switch to light mode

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
  - pymdownx.details

# MathJax 3.2.2 is served from the site itself (javascripts/mathjax/), so math renders offline
extra_javascript:
  - javascripts/mathjax.js
  - javascripts/mathjax/tex-chtml-full.js

# Opened from file://, search reads its index from search/search_index.js (offline plugin) in a
# worker that the iframe-worker shim provides there (iframe-worker 1.0.4's shim, MIT, vendored
# in javascripts/iframe-worker/ instead of the plugin's CDN copy)
extra:
  polyfills:
    - javascripts/iframe-worker/shim.js

plugins:
  - search
  - offline
  - mkdocs-jupyter:
      include: ["*.ipynb"]
      execute: false
      cache: false
      include_requirejs: false
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          options:
            docstring_style: null
            show_root_heading: true
            show_root_full_path: true
            show_root_toc_entry: true
            show_source: false
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            show_bases: true
            filters: ["!^_"]
            heading_level: 2

nav:
  - Home: index.md
  - Guide:
      - The model: model.md
      - Linear analysis: linear_analysis.md
      - Presets: presets.md
      - Sweeps: sweeps.md
      - Accuracy of a sweep: accuracy.md
      - Sweeps on a cluster: cluster.md
      - Inverse design: design.md
      - Identification from motion: identify_motion.md
      - Applications: applications.md
      - Attitude and animation: attitude.md
      - Paper errata: paper_errata.md
      - The command line: cli.md
      - Errors and their remedies: errors.md
  - Notebooks:
      - Linear analysis: notebooks/linear_analysis.ipynb
      - Inverse design: notebooks/inverse_design.ipynb
      - Harvester design: notebooks/harvester_design.ipynb
      - Identification from motion: notebooks/identify_motion.ipynb
  - API reference:
      - reference/index.md
      - Model: reference/model.md
      - Analysis: reference/analysis.md
      - Batch: reference/batch.md
      - Design: reference/design.md
      - Applications: reference/applications.md
      - I/O and plots: reference/io.md
  - Benchmarks: BENCHMARKS.md
  - Development:
      - Architecture: architecture.md
  - Changelog: CHANGELOG.md
