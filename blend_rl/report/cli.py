"""Command line of ``python -m blend_rl.report`` (report.md for run folders, or the ``compare`` subcommand)."""

from __future__ import annotations

import argparse
import sys

from blend_rl.errors import BlendError
from blend_rl.report.aggregate import F1_LEVELS
from blend_rl.report.compare import compare_main
from blend_rl.report.markdown import write_report
from blend_rl.report.plots import LOCATIONS
from blend_rl.run_folder import disk_error_line

#: The first line of the package docstring, as ``--help`` shows it.
DESCRIPTION = "Aggregate Taxi blending runs into a markdown report with learning-curve and policy-map plots."


def main(argv=None) -> int:
    """Command line: ``python -m blend_rl.report ROOT [--out DIR] [--passenger P] [--destination D]
    [--f1-levels F1 ...]``, or ``python -m blend_rl.report compare ...`` (:func:`compare_main`).

    Prints the markdown to stdout. Returns (and exits with) 0 on success, 2 on an input error such as a folder
    without any ``metrics.json``.
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["compare"]:
        return compare_main(argv[1:])
    parser = argparse.ArgumentParser(
        prog="python -m blend_rl.report",
        description=DESCRIPTION,
        epilog="python -m blend_rl.report compare ROOT_A ROOT_B [--mode M] "
        "[--labels A B]: one mode's learners in two rounds, paired per seed",
    )
    parser.add_argument(
        "root",
        nargs="+",
        help="multirun folder(s) (searched recursively for metrics.json; "
        "several: read together, e.g. a later sweep of one mode beside the first)",
    )
    parser.add_argument("--out", default=None, help="output folder for report.md and PNGs (default: ROOT)")
    parser.add_argument(
        "--passenger",
        default="R",
        choices=[*LOCATIONS, "taxi"],
        help="passenger location in the policy maps (default R; 'taxi' = already picked up)",
    )
    parser.add_argument(
        "--destination", default="B", choices=list(LOCATIONS), help="destination in the policy maps (default B)"
    )
    parser.add_argument(
        "--f1-levels",
        type=float,
        nargs="+",
        default=list(F1_LEVELS),
        metavar="F1",
        help="drumming runs: validation F1 levels to report frames-to-reach for (default 0.9 0.95)",
    )
    args = parser.parse_args(argv)
    bad = [f for f in args.f1_levels if not 0.0 < f <= 1.0]
    if bad:
        parser.error(f"--f1-levels {bad}: an onset F1 level lies in (0, 1]")
    try:
        path = write_report(
            args.root, args.out, passenger=args.passenger, destination=args.destination, f1_levels=tuple(args.f1_levels)
        )
    except BlendError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a full or read-only --out: one line naming the file
        line = disk_error_line(exc)
        if line is None:
            raise
        print(f"error: {line}", file=sys.stderr)
        return 2
    print(path.read_text())
    print(f"report written to {path}", file=sys.stderr)
    return 0
