"""posebench report: plots and a static HTML/Markdown report built from benchmark result files.

Entry point: ``python -m reports RESULTS_DIR --out reports/out [--baseline RESULTS_DIR2]``.

Inputs (all optional except that RESULTS_DIR must exist; missing parts are named in the report):
  RESULTS_DIR/runs/*.json                      search-run files (posebench run), schema_version 1
  RESULTS_DIR/transitions/summary.json         transition scores (posebench transitions)
  RESULTS_DIR/transitions/traces/*.json        per-frame joint positions of a few transitions

Modules: load (read + validate files), metrics (Pareto frontier, best setting at a recall target, growth
exponents, baseline ratios), fig_* (one module per figure family; every figure function returns the
series it drew), tables, writers (HTML and Markdown), build (puts it together).
"""

SCHEMA_VERSION = 1
