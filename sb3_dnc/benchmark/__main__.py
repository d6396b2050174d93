"""Command line of the benchmark grid.

Run (or resume) a grid::

    python -m sb3_dnc.benchmark --tasks Lobbing-v0 --methods trpo dnc --penalties 0.01 0.1 --seeds 0 1 2 \\
        --budget cpu --out runs/lobbing

Write its report (Markdown tables, PNG curves, CSV)::

    python -m sb3_dnc.benchmark report runs/lobbing [runs/lobbing_sweep ...] [--to docs/benchmarks/lobbing]
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from sb3_dnc.benchmark.grid import ABLATIONS, DEFAULT_PARTITION, PARTITIONS, TABLE1_METHODS, GridSpec, run_grid
from sb3_dnc.benchmark.report import write_report


def run_parser() -> argparse.ArgumentParser:
    """The arguments of a grid run."""
    parser = argparse.ArgumentParser(prog="python -m sb3_dnc.benchmark", description="Run or resume the DnC grid.")
    parser.add_argument("--tasks", nargs="+", default=["Lobbing-v0"], help="paper tasks, reduced tasks or Gymnasium ids")
    parser.add_argument("--methods", nargs="+", default=list(TABLE1_METHODS), help="keys of sb3_dnc.methods.METHODS")
    parser.add_argument("--penalties", nargs="+", type=float, default=[0.01, 0.1, 1.0],
                        help="penalty sweep (methods without a penalty run once)")
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    parser.add_argument("--budget", choices=["smoke", "cpu", "paper"], default="cpu")
    parser.add_argument("--partitions", nargs="+", choices=sorted(PARTITIONS), default=[DEFAULT_PARTITION],
                        help="partitions of DnC (Appendix C); other variants use the default")
    parser.add_argument("--ablations", nargs="*", choices=sorted(ABLATIONS), default=[],
                        help="oracle ablations (Appendix D)")
    parser.add_argument("--iterations", type=int, default=None, help="override the budget's iterations")
    parser.add_argument("--no-normalize", action="store_true", help="train without VecNormalize")
    parser.add_argument("--out", required=True, help="experiment folder (Tune's storage_path); rerun to resume")
    parser.add_argument("--address", default=None, help="attach to this Ray cluster instead of starting a local Ray")
    parser.add_argument("--num-cpus", type=int, default=None, help="CPUs of the local Ray (default: all)")
    parser.add_argument("--ray-temp-dir", default=None, help="temporary folder of the local Ray")
    parser.add_argument("--restart-errored", action="store_true", help="on resume, rerun failed trials")
    parser.add_argument("--no-report", action="store_true", help="do not write the report after the run")
    return parser


def report_parser() -> argparse.ArgumentParser:
    """The arguments of the report command."""
    parser = argparse.ArgumentParser(prog="python -m sb3_dnc.benchmark report", description="Report a grid.")
    parser.add_argument("out", nargs="+", help="the grid's folder (--out of the run); several are reported together")
    parser.add_argument("--to", default=None, help="folder of the report (default: OUT/report)")
    parser.add_argument("--title", default=None, help="heading of the Markdown report")
    parser.add_argument("--tasks", nargs="+", default=None, help="report only these tasks (default: all)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """
    Entry point: ``report DIR`` writes a report, anything else runs (or resumes) a grid.

    :param argv: the arguments (default: ``sys.argv[1:]``)
    :return: the exit status
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "report":
        args = report_parser().parse_args(argv[1:])
        for path in write_report(args.out, args.to, title=args.title, tasks=args.tasks):
            print(path)
        return 0
    if argv and argv[0] == "run":
        argv = argv[1:]
    args = run_parser().parse_args(argv)
    spec = GridSpec(tasks=args.tasks, methods=args.methods, penalties=args.penalties, seeds=args.seeds,
                    budget=args.budget, partitions=args.partitions, ablations=args.ablations,
                    normalize=not args.no_normalize,
                    overrides={} if args.iterations is None else {"iterations": args.iterations})
    from sb3_dnc.benchmark.grid import init_ray

    init_ray(args.address, args.num_cpus, args.ray_temp_dir)
    results = run_grid(spec, args.out, restart_errored=args.restart_errored)
    print(f"{len(results)} trials, {results.num_errors} failed (see the report for the others' status)")
    if not args.no_report:
        for path in write_report(args.out):
            print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
