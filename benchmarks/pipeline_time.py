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
warm="pipeline.series:warm").start()``, the warm-up included): its wall time, each worker's CPU time
afterwards and the main process's (psutil), then with ``--idle S`` the CPU time each process spends in
S seconds of an idle engine (Dask's periodic callbacks, paid however busy the workers are), ``--repeat``
times. ``--processes`` runs the job with a psutil poll of this process's threads (the main thread, Dask's
event loop, which runs the scheduler, the nannies and the client, numba's threads) and of its child
processes (the workers, the background compile) every 0.2 s, and prints each one's CPU time.
``--dask-defaults`` runs every other repetition with distributed's own periodic callbacks instead of the
engine's quieter ones (``pipeline.engine.QUIET_TIMERS``), to compare the two in the same process.

Run:  python benchmarks/pipeline_time.py [--cold] [--sequential] [--one-worker] [--repeat N] [--timeline]
      [--worker-nice N] [--figures {idle,done,at once}] [--worker-start [--idle S]] [--processes]
      [--dask-defaults]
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


def timed(config, out, early_start: bool = True, timeline: list | None = None,
          docs: list | None = None) -> tuple[float, dict, float, float]:
    """Wall time [s] of the job ``config`` written to ``out``, its phase times [s], the CPU time [s] this
    process and its finished children (the workers) used, and this process's own share of it [s] (the main
    process, whose chain is the job's critical path).

    ``config``: the run configuration; ``out``: the output folder; ``early_start``: run_pipeline's option;
    ``timeline``: a list for the job's schedule (run_pipeline's ``timeline``), or None; ``docs``: a list to
    which the job's summary is appended (None: not kept).
    """
    cpu0, own0 = _cpu(), _cpu(own=True)
    t0 = time.perf_counter()
    doc = run_pipeline(config, out, progress=False, early_start=early_start, timeline=timeline)
    if docs is not None:
        docs.append(doc)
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


class ProcessCPU:
    """CPU time [s] of this process's threads (by Python thread name; "native" for threads Python did not
    start, numba's) and of its child processes (by pid, with their command line) while the block runs,
    polled with psutil every ``interval`` [s] in a thread of its own (its own CPU time is listed as
    "cpu-poll"), so that a process or thread gone before the end keeps its last reading."""

    def __init__(self, interval: float = 0.2):
        import threading

        self.interval = interval
        self.threads: dict[int, tuple[str, float]] = {}
        self.children: dict[int, tuple[str, float]] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._poll, name="cpu-poll", daemon=True)

    def sample(self) -> None:
        """Read every thread's and child process's CPU time now."""
        import threading

        import psutil

        me = psutil.Process()
        names = {t.native_id: t.name for t in threading.enumerate()}
        for th in me.threads():
            name = names.get(th.id) or self.threads.get(th.id, ("native", 0.0))[0]
            self.threads[th.id] = (name, th.user_time + th.system_time)
        for child in me.children(recursive=True):
            try:
                with child.oneshot():
                    cmd = " ".join(child.cmdline()) or self.children.get(child.pid, ("?", 0.0))[0]
                    self.children[child.pid] = (cmd, sum(child.cpu_times()[:2]))
            except psutil.Error:  # gone meanwhile: its last reading stays
                pass

    def _poll(self) -> None:
        while not self._stop.wait(self.interval):
            self.sample()

    def __enter__(self):
        self.sample()
        self.first = (dict(self.threads), dict(self.children))
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()
        self.sample()

    def by_thread(self) -> dict[str, float]:
        """CPU time [s] of this process's threads while the block ran, summed by name (numbered names, e.g. a
        pool's, as one)."""
        out: dict[str, float] = {}
        for tid, (name, cpu) in self.threads.items():
            key = name.rstrip("0123456789_- ") or name
            out[key] = out.get(key, 0.0) + cpu - self.first[0].get(tid, ("", 0.0))[1]
        return out

    def by_child(self) -> dict[int, tuple[str, float]]:
        """Each child process's command line and CPU time [s] while the block ran."""
        return {pid: (cmd, cpu - self.first[1].get(pid, ("", 0.0))[1]) for pid, (cmd, cpu) in self.children.items()}


def _kind(cmd: str) -> str:
    """What a child process of the job is, from its command line ``cmd``."""
    if "resource_tracker" in cmd:
        return "multiprocessing's resource tracker"
    if "spawn_main" in cmd:
        return "Dask worker"
    if "warm_kernels" in cmd:
        return "background compile of the lumped kernels"
    return cmd[:60]


def print_processes(cpu: ProcessCPU) -> None:
    """Print the CPU time [s] of each thread and child process while ``cpu``'s block ran, and their sums.

    ``cpu``: the readings.
    """
    threads, children = cpu.by_thread(), cpu.by_child()
    for k, v in sorted(threads.items(), key=lambda kv: -kv[1]):
        if v >= 0.005:
            print(f"    main process, thread {k}: {v:.2f} CPU-s")
    for pid, (cmd, c) in sorted(children.items()):
        if c >= 0.005:
            print(f"    child {pid} ({_kind(cmd)}): {c:.2f} CPU-s")
    print(f"    sum: main process {sum(threads.values()):.2f} CPU-s, children "
          f"{sum(c for _, c in children.values()):.2f} CPU-s")


def worker_start(repeat: int, idle: float, dask_defaults: bool) -> None:
    """Print the wall time of the job's engine start (two workers and their warm-up), each worker's and the
    main process's CPU time [s] in it, and then the CPU time of each in ``idle`` seconds of an idle engine,
    ``repeat`` times.

    ``repeat``: how many starts; ``idle``: the idle time measured after each start [s] (0: none);
    ``dask_defaults``: every other start with distributed's own periodic callbacks.
    """
    import copy

    from pipeline import engine as engine_module
    from pipeline.engine import Engine

    quiet = copy.deepcopy(engine_module.QUIET_TIMERS)
    for k in range(repeat):
        defaults = dask_defaults and k % 2 == 1
        engine_module.QUIET_TIMERS = {} if defaults else quiet
        label = "distributed's periodic callbacks" if defaults else "the engine's (QUIET_TIMERS)"
        t0 = time.perf_counter()
        engine = Engine(workers=2, warm="pipeline.series:warm")
        try:
            with ProcessCPU() as started:
                engine.start()
            wall = time.perf_counter() - t0
            load = os.getloadavg()
            print(f"engine start (2 workers, warm-up), {label}: {wall:.1f} s wall; load average "
                  f"{load[0]:.2f} {load[1]:.2f}")
            print_processes(started)
            if idle > 0:
                with ProcessCPU() as idled:
                    time.sleep(idle)
                print(f"  idle for {idle:g} s:")
                print_processes(idled)
        finally:
            engine.close()
            engine_module.QUIET_TIMERS = quiet


def results_digest(doc: dict) -> str:
    """A digest of a job's results in its summary ``doc``: the cases, the verification runs and the
    cross-fidelity comparison, without any time measured (keys naming a time or a wall time)."""
    import hashlib

    def strip(x):
        if isinstance(x, dict):
            return {k: strip(v) for k, v in x.items() if "time" not in k and "wall" not in k}
        if isinstance(x, list):
            return [strip(v) for v in x]
        return x

    kept = {k: strip(doc.get(k)) for k in ("cases", "verification", "cross_fidelity")}
    return hashlib.sha256(json.dumps(kept, sort_keys=True).encode()).hexdigest()[:16]


def processes(args) -> None:
    """Run the default job ``args.repeat`` times (every other one with distributed's own periodic callbacks
    with ``args.dask_defaults``) and print the CPU time of each thread of this process and of each child
    process.

    ``args``: the parsed command line.
    """
    import copy

    from pipeline import engine as engine_module

    quiet = copy.deepcopy(engine_module.QUIET_TIMERS)
    config = load_config()
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeat):
            defaults = args.dask_defaults and k % 2 == 1
            engine_module.QUIET_TIMERS = {} if defaults else quiet
            try:
                docs, events = [], []
                with ProcessCPU() as cpu:
                    wall, t, total, own = timed(config, f"{tmp}/job{k}", timeline=events, docs=docs)
            finally:
                engine_module.QUIET_TIMERS = quiet
            label = "default job, distributed's periodic callbacks" if defaults else "default job"
            report(label, wall, t, total, config.workers, own)
            print_processes(cpu)
            # a worker's CPU outside its tasks: its start (spawn, imports, warm-up), Dask's periodic callbacks
            # and the task data in and out (a task's CPU is its process's, all threads, while it ran)
            outside = []
            for pid, (_, c) in sorted(cpu.by_child().items()):
                tasks = [e for e in events if e["where"] == f"worker {pid}"]
                if tasks:
                    in_tasks = sum(e.get("cpu") or 0.0 for e in tasks)
                    outside.append(c - in_tasks)
                    print(f"    worker {pid}: {len(tasks)} tasks, {in_tasks:.2f} CPU-s in them, {c - in_tasks:.2f} "
                          "CPU-s outside")
            print(f"    the workers' CPU outside their tasks: {sum(outside):.2f} CPU-s")
            print(f"    results digest {results_digest(docs[0])} (the cases, the runs, the comparison; no times)")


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
    ap.add_argument("--idle", type=float, default=0.0,
                    help="with --worker-start: also the CPU time of S seconds of an idle engine")
    ap.add_argument("--processes", action="store_true", help="the CPU time of each process and thread of the job")
    ap.add_argument("--dask-defaults", action="store_true",
                    help="every other repetition with distributed's own periodic callbacks")
    args = ap.parse_args()
    if args.worker_start:
        worker_start(args.repeat, args.idle, args.dask_defaults)
        return
    if args.processes:
        processes(args)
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
