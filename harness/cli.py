"""The ``harness`` command.

    harness validate FMU [FMU ..] [--b B] [--k K ..] [--json REPORT] [--html DIR] [--timeout S]

Exit status: 0 if every check passed, 1 if a check failed, 2 if an FMU could not be validated
(not an FMU, variables missing, it does not start, hangs or crashes) or the arguments are wrong.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .fmu_interface import InterfaceError

EXIT_PASS, EXIT_FAIL, EXIT_UNUSABLE = 0, 1, 2


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="harness", description="Validate swimmer FMUs through fmpy.")
    sub = parser.add_subparsers(dest="command", required=True)
    v = sub.add_parser("validate", help="run the scenarios and checks on each FMU",
                       description="Run the documented scenarios on each FMU (each in a fresh process) and "
                                   "check conservation, the linearised model, symmetry and consistency.")
    v.add_argument("fmus", nargs="+", type=Path, metavar="FMU")
    v.add_argument("--b", type=float, default=None, help="aspect ratio for the scenarios (default: per link count, "
                   "a linearly stable point: 2 for one link, 0.1 otherwise)")
    v.add_argument("--k", type=float, nargs="+", default=None,
                   help="spring stiffness, one for every hinge or one per hinge (default 0.35 for two links, 0.6)")
    v.add_argument("--json", type=Path, default=None, help="write the JSON report here")
    v.add_argument("--html", type=Path, default=None, help="write the HTML report(s) with figures into this folder")
    v.add_argument("--timeout", type=float, default=60.0,
                   help="seconds of stepping allowed per scenario; a slower run stops there and fails its checks "
                        "(default 60; a correct run takes 1 to 5 s)")
    v.add_argument("--workers", type=int, default=2, help="scenarios run at once (default 2)")
    v.add_argument("--quiet", action="store_true", help="no progress bars")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.timeout <= 0 or args.workers < 1:
        print("harness: error: --timeout must be > 0 and --workers >= 1", file=sys.stderr)
        return EXIT_UNUSABLE
    from . import report as reports
    from .validate import ValidationError, validate

    done, status = [], EXIT_PASS
    for path in args.fmus:
        try:
            result = validate(path, args.b, args.k, args.timeout, args.workers, progress=not args.quiet)
        except (InterfaceError, ValidationError, ValueError) as err:
            print(f"harness: error: {err}", file=sys.stderr)
            status = EXIT_UNUSABLE
            continue
        print(reports.table(result), flush=True)
        done.append(result)
        if not result.passed and status == EXIT_PASS:
            status = EXIT_FAIL
        if args.html is not None:
            folder = args.html / result.fmu.model_name if len(args.fmus) > 1 else args.html
            print(f"  report: {reports.write_html(result, folder)}")
    if args.json is not None and done:
        reports.write_json(done, args.json)
        print(f"JSON report: {args.json}")
    if len(done) > 1:
        print("summary: " + ", ".join(f"{r.fmu.model_name} {'PASS' if r.passed else 'FAIL'}" for r in done))
    return status


if __name__ == "__main__":
    sys.exit(main())
