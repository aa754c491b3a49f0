# The documentation site: `mkdocs build --strict` (CI builds it, tests/test_docs_build.py too).
# The README is the repository's front door; docs/index.md is the site's.
site_name: fms-bench
site_description: A benchmark suite for AGV scheduling in a flexible manufacturing system (SimPy).
docs_dir: docs
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy

nav:
  - Home: index.md
  - Using it:
      - The command line: cli.md
      - Scenarios and the suite: scenarios.md
      - Dispatchers: dispatchers.md
      - Learners: learners.md
      - Train and evaluate: train-evaluate.md
      - Reports and the leaderboard: reports.md
      - RL environments: rl-environments.md
      - Fleet dispatch and deep RL: fleet-dispatch.md
      - Reproducing the paper: paper.md
  - Testbeds:
      - How a testbed plugs in: testbeds.md
      - The multi-agent taxi: taxi.md
      - The trash collection task: trash.md
  - The model: model.md
  - Testing: testing.md
  - API reference:
      - fms: api/fms.md
      - fms.envs: api/fms-envs.md
      - dispatchers: api/dispatchers.md
      - learners: api/learners.md
      - testbeds: api/testbeds.md
      - reports: api/reports.md
      - fms_bench: api/fms_bench.md

# Reports the tools wrote, committed as examples: in the site, linked from the pages, not in
# the navigation.
not_in_nav: |
  example-report/
  leaderboard/
  leaderboard-deep/
  reproduction/
  trash-report/

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            # Read the source, never import it: where the learners are compiled in place
            # (an editable install, setup.py), importing would find the extensions.
            allow_inspection: false
            docstring_style: google
            members_order: source
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            filters: ["!^_"]
            show_if_no_docstring: false
            merge_init_into_class: true
