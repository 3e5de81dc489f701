# The documentation site: `make docs` builds it into site/; `make test` builds it in strict mode
# (any warning, such as a broken link or anchor, or a page missing from nav, fails the build).
site_name: msviper-gym
site_description: >-
  Distil reinforcement-learning navigation policies into decision trees you can read, verify and
  fix (MSVIPER), as a Gymnasium plugin ecosystem.
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      primary: teal
      accent: teal

markdown_extensions:
  - admonition
  - attr_list
  - def_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.details

plugins:
  - search

validation:
  omitted_files: warn
  not_found: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - Architecture: architecture.md
  - Environments:
      - MSViper/Indoor-v0: envs/indoor.md
      - MSViper/FindFollow-v0: envs/findfollow.md
      - MSViper/Terrain-v0: envs/terrain.md
      - Any Gymnasium env: envs/any.md
  - Distillation: distillation.md
  - Distilling your own env: any-env.md
  - Trees and TreePolicy: tree.md
  - Fixing trees: fixing.md
  - Verifying trees: verification.md
  - Writing a plugin: plugins.md
  - Command line: cli.md
  - Reproductions: reproductions.md
