site_name: adgt
site_description: Certified Nash equilibria of the adversarial graph-traversal game
docs_dir: docs
strict: true
# a link to a missing heading or anchor (theory.md#eq-6) fails the strict build
validation:
  anchors: warn
exclude_docs: |
  make_figures.py
  make_screenshots.py
  sphinx_roles.py
  figures/*.md
nav:
  - Home: index.md
  - Tutorial: tutorial.md
  - How-to guides:
      - Reproducing the paper: reproducing-the-paper.md
      - Performance: performance.md
      - State tables and notebooks: results.md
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
  # no web fonts: the theme would load them from outside the site; the system's fonts serve
  font: false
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
# formulas: KaTeX 0.19.1 (the npm package's dist/ files, unmodified, with its MIT licence) typesets
# what arithmatex marks, in the browser, from the site itself; no request leaves the site
extra_css:
  - assets/katex/katex.min.css
extra_javascript:
  - assets/katex/katex.min.js
  - javascripts/katex.js
# the docstrings' Sphinx roles (:math:`x`, :func:`f`) rendered: formulas typeset, prefixes dropped
hooks:
  - docs/sphinx_roles.py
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
