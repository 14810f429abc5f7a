# The documentation: `mkdocs build --strict` (tests/test_docs.py builds it, warnings as
# errors). mkdocs rather than Sphinx: the pages are Markdown, as the README they grew out
# of, and mkdocstrings renders the numpy-style docstrings (griffe's numpy parser) without
# a reST layer.
site_name: forcectrl
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  hooks.py
hooks:
  - docs/hooks.py
nav:
  - Home: index.md
  - Layout: layout.md
  - modelgen: modelgen.md
  - Runtime: runtime.md
  - Scenarios: scenarios.md
  - What is simulated: simulation.md
  - The controller learns the arm: adaptive-dynamics.md
  - Sweeps: sweeps.md
  - Explore: explore.md
  - Stability analysis: analysis.md
  - Embedded C: embedded.md
  - Identification: identification.md
  - Theory: theory.md
  - Command line: cli.md
  - Python API: api.md
  - Benchmarks: benchmarks.md
  - Notebooks: notebooks.md
validation:
  links:
    not_found: warn
    absolute_links: warn
    unrecognized_links: warn
    anchors: warn
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src, .]
          options:
            docstring_style: numpy
            show_source: false
            heading_level: 2
