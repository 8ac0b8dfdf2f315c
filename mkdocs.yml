# The documentation site: `make docs` builds it into site/ (mkdocs build --strict), `make
# docs-serve` serves it on http://127.0.0.1:8001/. It works offline: no web fonts
# (theme.font: false), no CDN; tests/docs_site/test_site.py builds it, checks that, and opens it in a
# browser. The figures are made from docs/data/*.json by docs/plots.py (a hook of the build).
site_name: grasp-planner
site_description: Force-closure planning of the n-th finger of a grasp, whole-grasp synthesis, a REST service.
site_url: http://127.0.0.1:8001/
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  font: false
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  palette:
    primary: indigo

hooks:
  - docs/plots.py

exclude_docs: |
  *.py

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_root_heading: true
            show_root_full_path: false
            show_source: false
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            heading_level: 2

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences

# a link to a page or an anchor that does not exist fails the strict build
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - What it is: index.md
  - Getting started: getting-started.md
  - The library:
      - Planning the n-th finger: library/planning.md
      - Using the engine directly: library/engine.md
      - Friction models: library/friction.md
      - Hands: library/hands.md
      - Conventions: library/conventions.md
      - How it works: library/how-it-works.md
      - Whole-hand collisions: library/hand-collisions.md
      - Planning with a hand: library/hand-plan.md
      - Contact forces and payload: library/forces.md
  - Synthesis: synthesis.md
  - Command line: cli.md
  - REST service:
      - The service and its docs page: service/index.md
      - "Who may call: tokens, CORS, fair sharing": service/access.md
      - The mesh store: service/store.md
      - Hands over REST: service/hands.md
      - Settings: service/settings.md
      - Python client: service/client.md
  - Batch runs: batch.md
  - Viewer: viewer.md
  - Meshes from the wild: meshes.md
  - Benchmarks:
      - Table I: benchmarks/table1.md
      - Friction: benchmarks/friction.md
      - Planning: benchmarks/planning.md
      - Batch runs: benchmarks/batch.md
      - Synthesis: benchmarks/synthesis.md
  - Reliability: reliability.md
  - Layout: layout.md
  - API reference:
      - Planning: reference/planning.md
      - Synthesis and whole grasps: reference/synthesis.md
      - The engine: reference/engine.md
      - Hands: reference/hands.md
      - Contact forces: reference/forces.md
      - Errors: reference/errors.md
