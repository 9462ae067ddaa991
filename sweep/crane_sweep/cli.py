"""crane-sweep: run, resume, check and report design studies of CraneAirship.fmu on Dask.

    crane-sweep check STUDY.toml                 validate only (nothing runs)
    crane-sweep run STUDY.toml [--out DIR] [--scheduler tcp://host:8786 | --workers N]
    crane-sweep report STUDY.toml [--out DIR]

`run` skips the runs already in DIR/results.csv (a stopped study resumes) and writes the report
at the end. Exit codes: 0 done, 2 a bad study file (the problem named), 1 anything else."""

import argparse
import pathlib
import sys

from .report import write_report
from .runner import run_study
from .study import StudyError, load_study


def _out(args, study):
    return pathlib.Path(args.out) if args.out else study.path.with_suffix("").parent / (study.path.stem + "-results")


def main(argv=None):
    p = argparse.ArgumentParser(prog="crane-sweep", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True)
    for name in ("check", "run", "report"):
        s = sub.add_parser(name)
        s.add_argument("study", help="the study file (TOML)")
        if name != "check":
            s.add_argument("--out", help="results folder [default: <study>-results next to the study file]")
        if name == "run":
            s.add_argument("--scheduler", help="address of a running Dask scheduler [default: start a LocalCluster]")
            s.add_argument("--workers", type=int, default=2, help="LocalCluster worker processes [default: 2]")
            s.add_argument("--no-progress", action="store_true", help="no progress bar")
            s.add_argument("--no-report", action="store_true", help="do not write the report")
    args = p.parse_args(argv)
    try:
        study = load_study(args.study)
    except StudyError as e:
        print(f"crane-sweep: {e}", file=sys.stderr)
        return 2
    if args.command == "check":
        print(f"{study.path}: {study.count()} runs of {study.horizon:g} s, "
              f"{len(list(range(0, study.count(), study.batch_size)))} batches; swept: {', '.join(study.sweep)}")
        return 0
    out = _out(args, study)
    try:
        if args.command == "run":
            if args.workers < 1:
                print("crane-sweep: --workers must be ≥ 1", file=sys.stderr)
                return 2
            o = run_study(study, out, scheduler=args.scheduler, workers=args.workers,
                          progress=not args.no_progress)
            print(f"{o.submitted} runs submitted, {o.written} written now ({o.errors} with an FMU error); "
                  f"results in {out / 'results.csv'}")
            if o.failed_runs:
                print(f"crane-sweep: {o.failed_runs} runs failed with their batch; run again to retry them",
                      file=sys.stderr)
                return 1
            if args.no_report:
                return 0
        for path in write_report(study, out):
            print(path)
    except StudyError as e:
        print(f"crane-sweep: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
