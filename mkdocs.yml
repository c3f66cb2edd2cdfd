site_name: rpd-groundstation
site_description: Ground station for underwater vehicles with the Robust PD controller (PD + SM-ESO + adaptive sign term), for simulation and ArduSub vehicles.
repo_url: https://github.com/rpd-groundstation/rpd-groundstation
edit_uri: ""
copyright: MIT License

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      primary: indigo

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.superfences
  - pymdownx.snippets:
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            heading_level: 2
            members_order: source
            filters: ["!^_"]

exclude_docs: |
  scripts/

validation:
  nav:
    omitted_files: warn
    not_found: warn
    absolute_links: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

nav:
  - Home: index.md
  - Getting started:
      - Install: getting-started/install.md
      - The simulator: getting-started/simulator.md
      - The TUI: getting-started/tui.md
  - BlueROV2 / ArduSub:
      - Is it for me?: ardusub/index.md
      - Setup: ardusub/setup.md
      - Bench check, propellers off: ardusub/bench-check.md
      - First dive: ardusub/first-dive.md
      - Thrust paths and calibration: ardusub/thrust-paths.md
      - Identification: ardusub/identification.md
      - Commissioning: ardusub/commission.md
      - Beside Cockpit and QGroundControl: ardusub/cockpit-qgc.md
      - Signing: ardusub/signing.md
      - Failsafes: ardusub/failsafes.md
      - Troubleshooting: ardusub/troubleshooting.md
  - Guides:
      - Depth changes and arming: guides/depth-changes.md
      - Multi-axis control: guides/multi-axis.md
      - Scripting client: guides/scripting.md
      - Logs and Foxglove: guides/logs-foxglove.md
      - Security across machines: guides/security.md
      - Transport faults: guides/fault-relay.md
      - Soak: guides/soak.md
      - The study on a cluster: guides/cluster.md
      - Configuration: guides/configuration.md
  - Research:
      - The paper in code: research/paper.md
      - Design notes: design.md
      - Deviations from the paper: research/deviations.md
      - Reproduce Table I: research/table-1.md
      - Fair comparison protocol: research/fair-comparison.md
      - Study results:
          - Reading the study: study/index.md
          - Study report: study/report.md
          - With the accelerometer: study/accel/report.md
          - With the accelerometer, tuned on a set of cases: study/accel/multi/report.md
          - Tuned on a set of cases, leonard: study/robust/leonard-report.md
          - Tuned on a set of cases, bluerov2_heavy: study/robust/bluerov2_heavy-report.md
          - Filtered derivative trade-off: study/tradeoff-dfilter.md
      - ArduSub SITL results: research/sitl-results.md
      - Firmware findings: research/firmware-findings.md
  - Reference:
      - Command line: reference/cli.md
      - Controllers and gains: reference/gains.md
      - Zenoh keys and records: reference/zenoh.md
      - Log columns: reference/log-columns.md
      - results.json: reference/results-json.md
      - bench.json: reference/bench-json.md
      - Python client: reference/client.md
  - Development:
      - Architecture: development/architecture.md
      - Adding a controller: development/adding-a-controller.md
      - Testing: development/testing.md
      - Performance: development/performance.md
      - Benchmark figures: development/benchmarks.md
  - Changelog: changelog.md
