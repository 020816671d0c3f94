# The docs site: `make docs` builds it into site/ (mkdocs build --strict: every warning is an error).
# It builds offline: no CDN, no network; the figures come from results/ and models/ (docs/_ext/hooks.py).
site_name: lathe_env
site_description: Chatter in turning a slender workpiece with a hydraulic active holder, as a Gymnasium environment
docs_dir: docs
site_dir: site
use_directory_urls: false  # site/index.html opens from the file system, every page a file

exclude_docs: |
  /_ext/

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Environments: environments.md
  - Physics: physics.md
  - Results in depth: results.md
  - Benchmark: benchmark.md
  - The machinist's benchmark: machinist.md
  - Training and the shipped models: training.md
  - Evaluate your controller: evaluate-your-controller.md
  - API: api.md
  - Speed: speed.md
  - Layout: layout.md
  - Changelog: changelog.md

theme:
  name: material
  font: false  # system fonts: no Google Fonts request when the site is read offline
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

hooks:
  - docs/_ext/hooks.py

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: numpy
            show_source: false
            merge_init_into_class: true
            members_order: source
            show_root_heading: true
            show_root_full_path: true
            show_signature_annotations: true
            separate_signature: true
            heading_level: 2
            extensions:
              - docs/_ext/griffe_roles.py:SphinxRoles

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
