# The documentation site: `make docs` builds it into site/ with --strict (a warning fails it).
site_name: ismc
site_description: Integral sliding mode control of a nonholonomic mobile robot (K-Team Koala), simulated and compiled
docs_dir: docs
site_dir: site
# docs/ is the project's own documentation folder: the site shows its pages in place (nothing is
# copied); the scripts that write its generated pages and figures (make_*.py) are code, not pages
exclude_docs: |
  make_*.py

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - toc.follow
    - content.code.copy

nav:
  - Home: index.md
  - Guides:
      - Paper notes: paper-notes.md
      - Architecture: architecture.md
      - The koala-lab scenario: koala-lab.md
      - The speed path's lead, identified: identify.md
      - The MuJoCo Koala: mujoco.md
      - Traction control: traction.md
      - Your own references (waypoints, CSV): references.md
      - Campaigns: campaigns.md
      - Hardware: hardware.md
      - Benchmarks: benchmarks.md
      - Testing: testing.md
      - Mutation results: mutation-results.md
      - Controllers compared: controllers.md
      - Bad inputs and how they end: errors.md
  - Command line: cli.md
  - API reference:
      - api/index.md
      - Simulation: api/simulation.md
      - Control: api/control.md
      - Models: api/models.md
      - References: api/references.md
      - Experiments: api/experiments.md
      - Storage (io): api/io.md
      - Report: api/report.md
      - Plants (MuJoCo): api/plants.md
      - Hardware: api/hardware.md

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences

plugins:
  - search
  - autorefs
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            docstring_section_style: table
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_symbol_type_heading: true
            show_symbol_type_toc: true
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
            signature_crossrefs: true
            heading_level: 2

validation:
  # links from a page to a file outside docs/ (the README, the source tree) are not pages of the
  # site; every other unresolved link or anchor fails the strict build
  omitted_files: warn
  absolute_links: info
  unrecognized_links: warn
  anchors: warn
