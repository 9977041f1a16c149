"""``suspopt sweep``: a case's design variables over a grid or a Sobol / Latin-hypercube sample, at
operating points (load states, road classes, speeds), on the Dask engine."""

from __future__ import annotations

import sys


def register(sub) -> None:
    from pipeline.cli_options import add_engine_options, add_progress_options

    p = sub.add_parser("sweep", help="evaluate a case's designs over a grid or sample, at several operating points",
                       description="A design sweep on the lumped models: a table (Parquet) of every design and "
                                   "operating point with the case's objective, every objective term and the ride "
                                   "metrics, and summary figures. Resumable from the finished batches.")
    p.add_argument("config", help="sweep file (TOML, schema suspopt.sweep/1)")
    p.add_argument("--out", default="out/sweep", help="output directory (default out/sweep)")
    p.add_argument("--resume", action="store_true", help="keep the finished batches of an earlier sweep in --out "
                                                         "with the same inputs and code; run only the missing ones")
    p.add_argument("--force", action="store_true", help="run a sweep of more than 1e7 points")
    add_progress_options(p)
    add_engine_options(p)
    p.set_defaults(func=run_sweep_command)


def run_sweep_command(args) -> int:
    from pipeline.cli_options import engine_progress, progress_from
    from pipeline.sweep import describe_points, load_sweep, run_sweep

    cfg = load_sweep(args.config, force=args.force)  # every mistake is reported before any work
    display = progress_from(args)
    print(f"sweep: {describe_points(cfg)}", file=sys.stderr)
    with display:
        progress = engine_progress(display, "sweep", "designs")
        doc = run_sweep(cfg, args.out, resume=args.resume, scheduler=args.scheduler, workers=args.workers,
                        progress=progress, notify=lambda msg: display.console.print(f"suspopt: {msg}", markup=False))
        progress.bar.done(f"{doc['batches_run']} batches run, {doc['batches_reused']} reused")
    rate = doc["rate_designs_per_s"]
    print(f"{doc['points']} points in {doc['batches']} batches of up to {doc['batch_size']} designs on {doc['engine']}"
          + (f": {rate:.0f} designs/s" if rate else ""))
    if doc["failed"]:
        for b, msg in doc["failed"].items():
            print(f"  batch {b} failed: {msg}")
        return 1
    print(f"table: {args.out}/sweep.parquet; figures: {args.out}/figures/")
    return 0
