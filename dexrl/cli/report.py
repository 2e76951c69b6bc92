"""dexrl-report DIR... [--out DIR]: Table I, learning curves and report.html from run folders, offline.

DIR may be a run folder, a sweep folder (outputs/runs) or any folder holding
them, and dexrl-eval folders (robustness grids, videos); broken or missing files
are listed as skipped in the report, never fatal.
"""

import argparse
import sys
from pathlib import Path

from .._atomic import check_writable_folder
from ..report import write_report
from ..report.runs import run_counts
from ._errors import friendly_errors


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(prog="dexrl-report", description=__doc__.splitlines()[0])
    parser.add_argument("dirs", nargs="+", type=Path, metavar="DIR", help="run, sweep or dexrl-eval folders")
    parser.add_argument("--out", type=Path, default=Path("outputs/report"), help="where to write (outputs/report)")
    args = parser.parse_args(argv)
    missing = [str(d) for d in args.dirs if not d.is_dir()]
    if missing:
        parser.error(f"not a folder: {', '.join(missing)}")
    _report(args.dirs, args.out)


@friendly_errors("dexrl-report")
def _report(dirs: list[Path], out: Path) -> None:
    check_writable_folder(out, f"--out {out}")  # before the runs are read
    report = write_report(dirs, out)
    print(f"{len(report.runs)} runs ({run_counts(report.runs)}), "
          f"{len(report.skipped)} skipped, {len(report.evaluations)} evaluations")
    for skipped in report.skipped:
        print(f"skipped {skipped.path}: {skipped.reason}", file=sys.stderr)
    for run in report.runs:
        for warning in run.warnings:
            print(f"warning {run.path}: {warning}", file=sys.stderr)
    for path in report.files:
        print(path)


if __name__ == "__main__":
    main()
