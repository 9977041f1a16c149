"""Wall time of the default job, ``suspopt run`` with the shipped configuration (issue 19 targets on the
project's 2-core machine: <= 120 s for the first run after an install, which compiles the kernels, and
<= 45 s warm), with each phase of summary.json's ``timings_s``, the CPU time of this process and of the
engine's workers, and the floor the two cores set (all CPU-seconds / 2). Compared in the same process:
the same job with its stages one after the other (``--sequential``: no early start of the workers and
of the runs that need no case optimum, figures drawn in place), and with one verification worker
(``--one-worker``: what the process pool buys). ``--cold`` runs the job in a fresh process with empty
kernel caches (``NUMBA_CACHE_DIR`` for this process, ``SUSPOPT_CACHE_DIR`` for the workers' seed), as the
first run after an install does. ``--timeline`` prints the schedule of each job (run_pipeline's
``timeline``): every case, main-process phase and wait, and every engine task (full-car run, ride run,
case figures) with the process it ran in, start and end in seconds from the job's start and the CPU time
of its process meanwhile (the main process's includes its engine and scheduler threads), and each
process's busy and idle time.

``--worker-nice N`` runs the job's local workers at niceness N instead of the job's 0 (the main process's
priority), and ``--figures done`` / ``--figures "at once"`` send each case's figure task to the workers
only once the cases are done / as soon as its case is done, instead of the job's "idle" (while the cases
run, only when no full-car run waits or runs), to compare the variants on a given machine (not with
``--cold``).

``--worker-start`` instead times the start of the job's engine alone (``Engine(workers=2,
warm="pipeline.series:warm").start()``, the warm-up included): its wall time and each worker's CPU time
afterwards (psutil), ``--repeat`` times.

Run:  python benchmarks/pipeline_time.py [--cold] [--sequential] [--one-worker] [--repeat N] [--timeline]
      [--worker-nice N] [--figures {idle,done,at once}] [--worker-start]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import resource
import subprocess
import sys
import tempfile
import time

from pipeline.config import load_config
from pipeline.job import run_pipeline


def timed(config, out, early_start: bool = True, timeline: list | None = None) -> tuple[float, dict, float, float]:
    """Wall time [s] of the job ``config`` written to ``out``, its phase times [s], the CPU time [s] this
    process and its finished children (the workers) used, and this process's own share of it [s] (the main
    process, whose chain is the job's critical path).

    ``config``: the run configuration; ``out``: the output folder; ``early_start``: run_pipeline's option;
    ``timeline``: a list for the job's schedule (run_pipeline's ``timeline``), or None.
    """
    cpu0, own0 = _cpu(), _cpu(own=True)
    t0 = time.perf_counter()
    doc = run_pipeline(config, out, progress=False, early_start=early_start, timeline=timeline)
    return time.perf_counter() - t0, doc["timings_s"], _cpu() - cpu0, _cpu(own=True) - own0


def print_timeline(events: list[dict], wall: float) -> None:
    """Print a job's schedule, process by process (the main process first, then each worker), and each
    process's time busy and idle until the job's end.

    ``events``: run_pipeline's timeline (what, where, start and end [s] from the job's start); ``wall``: the
    job's wall time [s].
    """
    by_where: dict[str, list[dict]] = {}
    for e in sorted(events, key=lambda e: e["start"]):
        by_where.setdefault(e["where"], []).append(e)
    for where in sorted(by_where, key=lambda w: (w != "main", w)):
        rows = by_where[where]
        # waits are not work; the main process's own work is what is not a wait
        busy = sum(e["end"] - e["start"] for e in rows if not e["what"].startswith("wait"))
        cpu = sum(e.get("cpu") or 0.0 for e in rows)
        label = "main process" if where == "main" else where
        print(f"  {label}: busy {busy:.1f} s of {wall:.1f} s, CPU {cpu:.1f} s in the spans listed")
        for e in rows:
            cpu = f"{e['cpu']:5.1f}" if e.get("cpu") is not None else "    -"
            span = f"{e['start']:6.1f} - {e['end']:6.1f} s  ({e['end'] - e['start']:5.1f} s, CPU {cpu} s)"
            print(f"    {span}  {e['what']}")
        if where != "main":
            gaps = [(a["end"], b["start"]) for a, b in zip(rows, rows[1:]) if b["start"] - a["end"] > 0.5]
            first, last = rows[0]["start"], rows[-1]["end"]
            idle = ", ".join(f"{a:.1f}-{b:.1f}" for a, b in gaps)
            print(f"    idle: before {first:.1f} s, after {last:.1f} s" + (f", and {idle}" if idle else ""))


def _cpu(own: bool = False) -> float:
    """CPU time [s] of this process and its finished children (``own``: of this process alone)."""
    me = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + (0.0 if own else kids.ru_utime + kids.ru_stime)


def report(label: str, wall: float, t: dict, cpu: float, workers: int, main_cpu: float | None = None) -> None:
    """Print one job's wall time, phases and CPU time.

    ``label``: what was run; ``wall``: its wall time [s]; ``t``: its timings_s [s]; ``cpu``: the CPU time
    [s] of the job's processes; ``workers``: the verification workers; ``main_cpu``: the main process's
    own CPU time [s] (None: not measured).
    """
    load = os.getloadavg()
    own = f" (main process {main_cpu:.1f} s)" if main_cpu is not None else ""
    print(f"{label}: {wall:.1f} s wall (targets: <= 120 s cold, <= 45 s warm), {workers} workers; "
          f"CPU {cpu:.1f} s{own}, floor on 2 cores {cpu / 2:.1f} s; load average {load[0]:.2f} {load[1]:.2f}")
    print("  phases: " + ", ".join(f"{k} {v:.1f} s" for k, v in t.items() if k != "total"))


def cold(args) -> None:
    """The job in a fresh Python process with empty kernel caches."""
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=f"{tmp}/numba", SUSPOPT_CACHE_DIR=f"{tmp}/suspopt")
        code = ("import json, sys, time, resource; sys.argv = ['x']; t0 = time.perf_counter(); "
                "from pipeline.job import run_pipeline; "
                "events = []; "
                f"doc = run_pipeline(None, {tmp!r} + '/out', progress=False, early_start={not args.sequential}, "
                "timeline=events); "
                "print(json.dumps([time.perf_counter() - t0, doc['timings_s'], events]))")
        cpu0 = _cpu()
        t0 = time.perf_counter()
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
        wall = time.perf_counter() - t0
        job_wall, t, events = json.loads(out.stdout.strip().splitlines()[-1])
        report("cold default job (fresh process, empty kernel caches" + (", sequential)" if args.sequential
                                                                         else ")"),
               wall, t, _cpu() - cpu0, load_config().workers)
        if args.timeline:
            print_timeline(events, job_wall)


def worker_start(repeat: int) -> None:
    """Print the wall time of the job's engine start (two workers and their warm-up) and each worker's CPU
    time [s] after it, ``repeat`` times.

    ``repeat``: how many starts.
    """
    import psutil

    from pipeline.engine import Engine

    for _ in range(repeat):
        t0 = time.perf_counter()
        engine = Engine(workers=2, warm="pipeline.series:warm")
        try:
            engine.start()
            wall = time.perf_counter() - t0
            cpu = [sum(psutil.Process(p).cpu_times()[:2]) for p in engine.worker_pids()]
        finally:
            engine.close()
        load = os.getloadavg()
        print(f"engine start (2 workers, warm-up): {wall:.1f} s wall; worker CPU "
              f"{', '.join(f'{c:.2f}' for c in cpu)} s; load average {load[0]:.2f} {load[1]:.2f}")


def main():
    """Time the default job (see the module docstring for the options)."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--cold", action="store_true", help="a fresh process with empty kernel caches")
    ap.add_argument("--sequential", action="store_true", help="also (with --cold: only) the job without early start")
    ap.add_argument("--one-worker", action="store_true", help="also the job with one verification worker")
    ap.add_argument("--repeat", type=int, default=1, help="runs of each variant")
    ap.add_argument("--timeline", action="store_true", help="print each job's schedule")
    ap.add_argument("--worker-nice", type=int, default=None,
                    help="the niceness of the job's local workers (default: the job's, 0)")
    ap.add_argument("--figures", choices=("idle", "done", "at once"), default=None,
                    help="when a case's figure task goes to the workers (pipeline.job._CaseFigures.SEND; "
                         "default: the job's, idle)")
    ap.add_argument("--worker-start", action="store_true", help="time the engine's start alone")
    args = ap.parse_args()
    if args.worker_start:
        worker_start(args.repeat)
        return
    from pipeline.job import _CaseFigures, _FullCarRuns

    if args.worker_nice is not None:
        _FullCarRuns.WORKER_NICE = args.worker_nice
    if args.figures:
        _CaseFigures.SEND = args.figures
    if args.cold:
        cold(args)
        return
    config = load_config()
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeat):
            variants = [("default job", config, f"{tmp}/default{k}", True)]
            if args.sequential:
                variants.append(("  the same, stages in sequence", config, f"{tmp}/seq{k}", False))
            if args.one_worker:
                variants.append(("  the same, one verification worker", dataclasses.replace(config, workers=1),
                                 f"{tmp}/serial{k}", True))
            for label, cfg, out, early in variants:
                events = [] if args.timeline else None
                wall, t, cpu, own = timed(cfg, out, early_start=early, timeline=events)
                report(label, wall, t, cpu, cfg.workers, own)
                if events is not None:
                    print_timeline(events, wall)


if __name__ == "__main__":
    main()
