site_name: epframework
site_description: Elastoplastic models of amorphous solids assembled from plugins and run from scene files
docs_dir: docs
site_dir: site
strict: true
extra_css: [stylesheets/extra.css]
theme:
  name: material
  features: [navigation.sections, content.code.copy]
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [".", "plugins"]
          options:
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            heading_level: 3
            members_order: source
            filters: ["!^_"]
nav:
  - Home: index.md
  - Physics: physics.md
  - Tutorial: tutorial.md
  - Python API: api.md
  - Scenes:
      - Scene reference: config.md
      - Output format: output.md
  - Results:
      - Finite-size scaling: results.md
      - The paper's results at the paper's scale: paper_results.md
      - Random walks: walkers.md
      - Lin–Wyart mean field: meanfield.md
      - Event-driven yielding: event_driven.md
      - Mechanical noise: mechanical_noise.md
      - Rheology (strain rate, imposed stress, thermal): rheology.md
      - "Cyclic shear: the absorbing-state transition": cyclic.md
      - Performance: performance.md
      - Statistics: statistics.md
  - Developers:
      - Architecture: architecture.md
      - Writing a plugin: plugins.md
      - Reliability: reliability.md
      - Sweeps on clusters: cluster.md
      - API reference: reference.md
      - Changelog: changelog.md
