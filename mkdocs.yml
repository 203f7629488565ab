# The documentation site: `pip install -e ".[docs]" && mkdocs build --strict` (CI treats warnings as errors).
site_name: ffsr-pin
site_description: Dynamics and control of free-floating space robots, built on Pinocchio
docs_dir: docs
site_dir: site
strict: true
# pages as theory.html, links to files: the built site browses from disk (file://), no server needed
use_directory_urls: false

theme:
  name: material
  font: false  # the system fonts: no Google Fonts request, the site works offline
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

exclude_docs: |
  griffe_rst.py
  javascripts/mathjax/README.md

nav:
  - Home: index.md
  - Theory: theory.md
  - The control law: control-law.md
  - Controllers: controllers.md
  - Task space: task-space.md
  - Events and capture: capture.md
  - Motion planning: planning.md
  - Tutorials:
      - Your own URDF: tutorials/own-urdf.md
      - An arm on a satellite: tutorials/arm-on-satellite.md
      - Your own controller: tutorials/own-controller.md
  - Command line: cli.md
  - Reproduction of the paper: reproduction.md
  - Visualization: visualization.md
  - Performance: performance.md
  - Campaigns: campaign.md
  - API reference: api.md

markdown_extensions:
  - admonition
  - attr_list
  - def_list
  - footnotes
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.superfences

# MathJax 3.2.2 is vendored (docs/javascripts/mathjax/: its tex-chtml component and CHTML fonts; see the README
# there), so the formulas typeset offline; the configuration must come first.
extra_javascript:
  - javascripts/mathjax.js
  - javascripts/mathjax/tex-chtml.js

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: google
            docstring_options:
              ignore_init_summary: true
              warn_unknown_params: false   # "q0, dq0: ..." entries name two parameters at once
              warn_missing_types: false    # the types are in the signatures (shown separately)
            extensions:
              - docs/griffe_rst.py:RestRoles
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
            signature_crossrefs: false
            filters: ["!^_"]
