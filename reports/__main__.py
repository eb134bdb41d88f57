"""Command line: python -m reports RESULTS_DIR --out reports/out [--baseline RESULTS_DIR2]."""

from __future__ import annotations

import argparse
import sys

from .build import build_report
from .load import ResultsError, SchemaError


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m reports",
        description=("Build the posebench report (index.html, report.md, figures.json and images) from a "
                     "results folder written by `posebench run` (RESULTS/runs/*.json) and `posebench "
                     "transitions` (RESULTS/transitions/). Missing parts are named in the report."))
    ap.add_argument("results", metavar="RESULTS_DIR", nargs="+",
                    help="results folder(s), e.g. results/default (several are read as one: results/default "
                         "results/scaling)")
    ap.add_argument("--out", default="reports/out", help="output folder (default: reports/out)")
    ap.add_argument("--baseline", metavar="RESULTS_DIR2",
                    help="an earlier results folder: adds a table of what got faster or slower")
    ap.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    args = ap.parse_args(argv)
    log = (lambda *a: None) if args.quiet else (lambda *a: print(*a, file=sys.stderr))
    try:
        out = build_report(args.results, args.out, args.baseline, log=log)
    except (ResultsError, SchemaError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except OSError as e:  # a write that failed (e.g. a full disk): the message names the path
        print(f"error: {e}", file=sys.stderr)
        return 1
    for n in out["not_run"]:
        log(f"report: not run: {n}")
    log(f"report: {len(out['figures'])} figures; open {args.out}/index.html")
    return 0


if __name__ == "__main__":
    sys.exit(main())
