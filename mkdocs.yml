# The documentation site: `mkdocs serve` (live preview at http://127.0.0.1:8000), `mkdocs build --strict`
# (what tests/repo/test_docs_site.py runs).  Tools: `pip install -c constraints.txt -e '.[docs]'`.
site_name: arlo_dag
site_description: Automated reinforcement learning as a cached DAG of pure stages
docs_dir: docs
site_dir: site
repo_name: arlo_dag
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - navigation.indexes
    - content.code.copy
    - search.highlight

# `mkdocs serve` rebuilds when these change too (the API pages read the code; two pages include root files)
watch:
  - arlo_dag
  - stages
  - COMPATIBILITY.md
  - benchmarks

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  not_found: warn
  anchors: warn

markdown_extensions:
  - admonition
  - attr_list
  - def_list
  - footnotes
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.highlight:
      anchor_linenums: true
  - pymdownx.inlinehilite
  - pymdownx.superfences
  # One source of truth: docs/compatibility.md and docs/benchmarks/*.md include the repository's own
  # COMPATIBILITY.md and benchmarks/*.md with `--8<-- "FILE"`, paths relative to this file's folder;
  # a missing file fails the build.
  - pymdownx.snippets:
      base_path:
        - !relative $config_dir
      check_paths: true

# griffe's warnings about how a docstring lays out its arguments are shown as info, not fatal (see the file)
hooks:
  - docs_hooks/griffe_tolerance.py

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            # Sphinx roles in docstrings (:class:`~x.Y`) shown as inline code (see the file)
            extensions:
              - docs_hooks/rst_roles.py:RstRolesAsCode
            docstring_style: google
            # Tolerant on purpose: the docstrings say "name (type, default): ..." and are being edited in
            # parallel with this site; griffe's warnings about a documented parameter it cannot match to
            # the signature (a **kwargs key, an attribute listed under Args) or a missing annotation would
            # fail the strict build without saying anything wrong about the code.
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_root_toc_entry: true
            show_object_full_path: false
            show_submodules: false
            show_if_no_docstring: false
            members_order: source
            filters: ["!^_"]
            group_by_category: true
            heading_level: 2
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: false
            docstring_section_style: table

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts:
      - Blocks, stages and pipelines: concepts/blocks.md
      - Cache keys: concepts/keys.md
      - The store: concepts/store.md
      - Budgets and continuation points: concepts/budgets.md
      - Tuners: concepts/tuners.md
      - Automatic blocks: concepts/automatic.md
      - How the engine is built: concepts/architecture.md
  - The cache's identity model and its limits: cache.md
  - The store format: store-format.md
  - How-tos:
      - Write a block: howto/write-a-block.md
      - Swap a block into a benchmarked pipeline: howto/swap-a-block.md
      - Tune on a cluster: clusters.md
      - Move a script from ARLO: howto/from-arlo.md
  - Command line: cli.md
  - Contributing: contributing.md
  - API reference:
      - reference/index.md
      - The package arlo_dag: reference/package.md
      - Units: reference/units.md
      - Engine: reference/engine.md
      - Store: reference/store.md
      - Identity: reference/identity.md
      - Blocks and metrics: reference/blocks.md
      - Tuners: reference/tuners.md
      - Core: reference/core.md
      - Block library (stages): reference/stages.md
  - Compatibility with ARLO: compatibility.md
  - Benchmarks:
      - benchmarks/index.md
      - Tuners: benchmarks/results_tuners.md
      - Environments: benchmarks/results_environments.md
      - Data blocks: benchmarks/results_data_blocks.md
      - Metrics: benchmarks/results_metrics.md
      - Online blocks: benchmarks/results_online.md
