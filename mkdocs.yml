# The documentation site: `make docs` builds it into site/ with warnings as errors (CI runs it with `make test`);
# `.venv/bin/mkdocs serve` previews it on http://127.0.0.1:8000 (stop `fpca serve` first, or add -a 127.0.0.1:8001).
site_name: fpca-kernels
site_description: Humanlike motion kernels as a service
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features: [navigation.sections, navigation.top, content.code.copy, search.suggest]
  palette:
    - scheme: default
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            heading_level: 3
            members_order: source
validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: warn
nav:
  - Home: index.md
  - Your first plan: first-plan.md
  - Using the service:
      - Kernel sets, builds, settings: usage.md
      - HTTP API: http.md
      - Sampled plans: sampling.md
      - Zenoh and live ingest: zenoh.md
      - ROS 2: ros2.md
      - Replicas: replicas.md
      - Reliability: RELIABILITY.md
  - Command line: cli.md
  - Python:
      - Python API: python.md
      - Reference: reference.md
  - Rerun: rerun.md
  - Recordings and rigs: rigs.md
  - Results:
      - Recognition and planning: results.md
      - Benchmarks: benchmarks.md
  - Inside:
      - How it works: how-it-works.md
      - Architecture: ARCHITECTURE.md
      - Development: development.md
      - Mutation testing: MUTATION.md
