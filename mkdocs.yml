site_name: adgt
site_description: Certified Nash equilibria of the adversarial graph-traversal game
docs_dir: docs
strict: true
exclude_docs: |
  make_figures.py
  make_screenshots.py
nav:
  - Home: index.md
  - Tutorial: tutorial.md
  - How-to guides:
      - Reproducing the paper: reproducing-the-paper.md
      - Performance: performance.md
      - State tables and notebooks: results.md
      - Cross-checking with PRISM-games: export.md
      - Cross-checking with PRISM-games: export.md
  - Explanation:
      - Theory: theory.md
      - Scenario library: library.md
  - Reference:
      - Model reference: models.md
      - CLI reference: cli.md
      - API reference: api.md
theme:
  name: material
  features:
    - content.code.copy
    - navigation.sections
    - toc.follow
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
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
extra_javascript:
  - javascripts/mathjax.js
  - https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-mml-chtml.js
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: numpy
            docstring_options:
              ignore_init_summary: true
              warnings: false
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
