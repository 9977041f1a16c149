"""Every numba compile of a workload: each dispatcher and signature compiled (or loaded from the cache),
with its own time (wall and this thread's CPU, nested compiles taken out) and the time including what it
compiled inside it, so the signatures that one kernel is compiled for and the kernels compiled twice show.

The workload runs in a fresh process with an empty ``NUMBA_CACHE_DIR`` (cold) unless ``--warm``:

* ``kernels`` (default): every lumped kernel a case runs, once (``lumped.models.warm_kernels.warm``);
* ``cases``: the default job's six cases with their landscapes (``lumped.study.cases.run_case``);
* ``job``: the whole default ``suspopt run`` (the engine's workers are other processes: only this
  process's compiles are listed);
* ``fullcar``: every full-car kernel a run compiles (``pipeline.series.warm``: the step-size check, a few
  steps of the van with samples, ``measure()``).

Run:  python benchmarks/compile_census.py [kernels|cases|job|fullcar] [--warm] [--top N]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # compile_log's timer


def _census(workload: str) -> list[dict]:
    """Run ``workload`` in this process with every ``Dispatcher.compile`` timed; returns one row per call
    that compiled or loaded a signature (in the order they finished).

    ``workload``: "kernels", "cases", "job" or "fullcar".
    """
    from compile_log import time_compiles  # tests/compile_log.py: the same timer for the test suite

    rows: list[dict] = []
    time_compiles(rows.append)
    t0 = time.perf_counter()
    if workload == "kernels":
        from lumped.models.warm_kernels import warm

        warm()
    elif workload == "fullcar":
        from pipeline.series import warm

        warm()
    elif workload == "cases":
        from lumped.study.cases import load_case, run_case
        from lumped.vehicle.description import load_vehicle
        from pipeline.config import load_config

        config = load_config()
        vehicle = load_vehicle()
        results: dict = {}
        for name in config.cases:
            case = load_case(name)
            prev = results.get(case.previous) if case.previous else None
            results[case.name] = run_case(case, vehicle=vehicle, previous=prev, method=config.method,
                                          landscape_n=config.landscape_n if len(case.design) >= 2 else None)
    else:
        from pipeline.job import run_pipeline

        with tempfile.TemporaryDirectory() as tmp:
            run_pipeline(None, f"{tmp}/out", progress=False)
    rows.append({"name": "(workload)", "wall": time.perf_counter() - t0})
    return rows


def main():
    """Run the census in a fresh process (see the module docstring) and print it."""
    ap = argparse.ArgumentParser()
    ap.add_argument("workload", nargs="?", default="kernels", choices=("kernels", "cases", "job", "fullcar"))
    ap.add_argument("--warm", action="store_true", help="keep the kernel caches (loads instead of compiles)")
    ap.add_argument("--top", type=int, default=40, help="rows to print, dearest first")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print("CENSUS " + json.dumps(_census(args.workload)))
        return
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ)
        if not args.warm:
            env.update(NUMBA_CACHE_DIR=f"{tmp}/numba", SUSPOPT_CACHE_DIR=f"{tmp}/suspopt")
        load = os.getloadavg()
        out = subprocess.run([sys.executable, __file__, args.workload, "--child"], env=env, capture_output=True,
                             text=True)
        if out.returncode:
            sys.exit(out.stderr)
    rows = json.loads(next(ln for ln in out.stdout.splitlines() if ln.startswith("CENSUS "))[7:])
    total = rows.pop()
    top = [r for r in rows if r["depth"] == 0]
    print(f"workload {args.workload} ({'warm' if args.warm else 'cold'} caches): {total['wall']:.1f} s wall; "
          f"{len(rows)} signatures compiled or loaded, {sum(not r['cached'] for r in rows)} compiled; "
          f"compile at top level {sum(r['wall'] for r in top):.1f} s wall, {sum(r['cpu'] for r in top):.1f} s "
          f"CPU; load average {load[0]:.2f} -> {os.getloadavg()[0]:.2f}")
    by_name: dict[str, list[dict]] = {}
    for r in rows:
        by_name.setdefault(r["name"], []).append(r)
    print("\nown time per dispatcher (nested compiles excluded), dearest first:")
    print(f"{'dispatcher':60s} {'sigs':>4s} {'own CPU s':>9s} {'own wall s':>10s} {'incl. wall s':>12s}")
    order = sorted(by_name.items(), key=lambda kv: -sum(r["own_cpu"] for r in kv[1]))
    for name, rs in order[:args.top]:
        print(f"{name[-60:]:60s} {len(rs):4d} {sum(r['own_cpu'] for r in rs):9.2f} "
              f"{sum(r['own_wall'] for r in rs):10.2f} {max(r['wall'] for r in rs):12.2f}"
              + ("  (cache)" if all(r["cached"] for r in rs) else ""))
    print("\ndispatchers with more than one signature:")
    for name, rs in order:
        if len(rs) > 1:
            print(f"  {name}")
            for r in rs:
                print(f"      {r['own_cpu']:6.2f} s CPU  ({r['sig'][:150]})" + ("  cache" if r["cached"] else ""))


if __name__ == "__main__":
    main()
