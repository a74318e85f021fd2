"""``python -m gcs_tools.report RUN``: the run folder's report page and figures.

Writes RUN/report.html and RUN/figures/*.png and prints the page's path. A folder that is
not a run folder (missing, no report.json) is a one-line error on stderr and exit code 1.
"""

from __future__ import annotations

import argparse
import sys

from gcs_tools.cli_args import EXIT_FAILURE, EXIT_OK
from gcs_tools.report.build import build_report
from gcs_tools.report.run_folder import RunFolderError

PROG = "python -m gcs_tools.report"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog=PROG, description=(
        "Write RUN/report.html (figures under RUN/figures/) from a fleet run folder; baselines are "
        "read from RUN/twins/rough and RUN/twins/periodic when present."))
    parser.add_argument("run", metavar="RUN", help="the run folder (python -m sitl.fleet --out RUN)")
    args = parser.parse_args(argv)
    try:
        page = build_report(args.run)
    except RunFolderError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    except (KeyError, ValueError, TypeError) as exc:
        # A run folder from another version of the stack, or a truncated log.
        print(f"{PROG}: {args.run} is not a run folder this report can read: {exc!r}", file=sys.stderr)
        return EXIT_FAILURE
    except OSError as exc:
        print(f"{PROG}: cannot write the report: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    print(page)
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
