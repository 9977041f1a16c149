"""CPU time of each figure type of ``suspopt run`` (issue 19: the figures were the largest part of the main
process's chain), drawn and written as PNG in this process, with the PNG's size. ``--against REF`` draws
every figure a second time with ``pipeline/plots.py`` as it was at the git revision REF, in turns with the
current module in the same process (so a busy neighbour slows both alike), and prints the ratio.

The case figures come from the shipped job's six cases, optimised here with their landscapes (about 40
CPU-s before the first figure); their data (:mod:`lumped.study.inspection`, which simulates the time
histories and the chirp) is computed once and timed on its own, as it does not depend on the drawing.
The verification and cross-fidelity figures need full-car runs: ``--job DIR`` takes them from an earlier
``suspopt run --out DIR`` (its MCAP recordings and summary.json).

``--engine`` (with ``--data``) runs the six figure tasks on the job's engine, two Dask workers warmed up as
the job's are, one task at a time as the job sends them while the cases run, and prints what the job's
workers pay: each task's CPU time as the job's timeline reports it (``figures_task`` itself), the workers'
whole CPU time over it (also unpickling the payload and Dask's own threads), and this process's CPU time
to send it.

Run:  python benchmarks/figures_speed.py [--job DIR] [--against REF] [--repeat N] [--cases A,B] [--keep DIR]
                                         [--data FILE] [--worker] [--engine]
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import json
import os
import pickle
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def load_plots(ref: str | None, tmp: Path):
    """``pipeline.plots`` (``ref`` None) or the module as it was at the git revision ``ref``, imported
    under another name from a copy in ``tmp``."""
    if ref is None:
        from pipeline import plots

        return plots
    text = subprocess.run(["git", "-C", str(REPO), "show", f"{ref}:pipeline/plots.py"], check=True,
                          capture_output=True, text=True).stdout
    path = tmp / "plots_ref.py"
    path.write_text(text)
    spec = importlib.util.spec_from_file_location("plots_ref", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def figure_data(names: list[str]) -> list[tuple]:
    """(result without its live simulation objects, convergence, characteristic curves, time histories,
    Bode data) of each of the cases ``names``, optimised here with their 40 x 40 landscapes."""
    from dataclasses import replace

    from lumped.study import inspection
    from lumped.study.cases import load_case, run_case
    from pipeline.job import case_name
    from pipeline.plots import _BANDS

    results, out = {}, []
    for name in names:
        case = load_case(name)
        prev = results.get(case_name(case.previous)) if case.previous else None
        if case.previous and prev is None:
            prev = run_case(load_case(case.previous))
        t = time.process_time()
        res = results[case.name] = run_case(case, previous=prev, landscape_n=40)
        t_case = time.process_time() - t
        t = time.process_time()
        conv = inspection.convergence(res)
        curves = inspection.characteristic_curves(res)
        hist = inspection.time_histories(res)
        bode = inspection.frequency_responses(res, bands_per_octave=_BANDS)
        print(f"  {case.name}: case {t_case:.1f} CPU-s, figure data {time.process_time() - t:.2f} CPU-s", flush=True)
        out.append((replace(res, problem=None, start_response=None, optimum_response=None), conv, curves, hist, bode))
    return out


def case_jobs(names: list[str], data_file: Path | None = None) -> list[tuple[str, str, object]]:
    """(figure type, case, a function of the plots module writing the figure into a folder) of the cases
    ``names``, optimised here with their 40 x 40 landscapes; or, when the pickle ``data_file`` exists, with
    the figure data it holds (written there otherwise), to time the drawing again without the cases."""
    import cloudpickle  # a dependency of dask

    if data_file is not None and data_file.exists():
        data = pickle.loads(data_file.read_bytes())
        data = [d for d in data if not names or d[0].case.name in names]
    else:
        data = figure_data(names)
        if data_file is not None:
            data_file.write_bytes(cloudpickle.dumps(data))  # the responses hold lambdas
    jobs = []
    for res, conv, curves, hist, bode in data:
        case = res.case
        land = res.landscape
        stem = case.name
        jobs += [("convergence", stem, lambda p, d, r=res, c=conv: p._save(p.convergence_figure(r, c),
                                                                          d / f"{r.case.name}_convergence", ("png",))),
                 ("landscape", stem, lambda p, d, r=res, c=conv, la=land: p._save(
                     p.landscape_figure(r, la, c), d / f"{r.case.name}_landscape", ("png",))),
                 ("characteristics", stem, lambda p, d, r=res, c=curves: p._save(
                     p.characteristics_figure(r, c), d / f"{r.case.name}_characteristics", ("png",))),
                 ("time_histories", stem, lambda p, d, r=res, h=hist: p._save(
                     p.time_histories_figure(r, h), d / f"{r.case.name}_time_histories", ("png",))),
                 ("bode", stem, lambda p, d, r=res, b=bode: p._save(p.bode_figure(r, b), d / f"{r.case.name}_bode",
                                                                   ("png",)))]
    return jobs


def job_jobs(job: Path) -> list[tuple[str, str, object]]:
    """The verification and cross-fidelity figures of the earlier job in ``job``."""
    from pipeline.mcap_io import read_recording
    from pipeline.outputs import file_stem

    doc = json.loads((job / "summary.json").read_text())
    jobs = []
    records = {}
    for m, sets in doc["verification"].items():
        records[m] = {s: read_recording(job / f"verification/{file_stem(m)}__{file_stem(s)}.mcap") for s in sets}
    for m, runs in records.items():
        def draw(p, d, m=m, runs=runs):
            fig = p.segments_figure(m, runs) if p._segmented(runs) else p.verification_figure(m, runs)
            return p._save(fig, d / f"{file_stem(m)}_verification", ("png",))
        jobs.append(("verification", m, draw))
    jobs.append(("verification_summary", "all", lambda p, d: p._save(p.verification_summary_figure(records),
                                                                     d / "verification_roll_summary", ("png",))))
    for m, block in doc.get("cross_fidelity", {}).items():
        jobs.append(("cross_fidelity_frf", m, lambda p, d, b=block, m=m: p._save(
            p.cross_fidelity_frf_figure(b), d / f"{file_stem(m)}_frf", ("png",))))
        jobs.append(("cross_fidelity_changes", m, lambda p, d, b=block, m=m: p._save(
            p.cross_fidelity_change_figure(b), d / f"{file_stem(m)}_changes", ("png",))))
    return jobs


def worker_tasks(data_file: Path, out: Path) -> None:
    """Run :func:`pipeline.case_job.figures_task` on every case of the pickle ``data_file`` (written by
    ``--data``) as an engine worker does, in this fresh process, writing into ``out``: first each case's
    problem is rebuilt and simulated once (the worker's warm-up loads the kernels before its first task),
    then the tasks, each timed; the first also imports matplotlib and warms its caches."""
    import cloudpickle  # noqa: F401  (the pickle's lambdas)

    t0 = time.process_time()
    from lumped.study.cases import Problem
    from pipeline.case_job import _vehicle, figures_payload, figures_task

    data = pickle.loads(data_file.read_bytes())
    for res, *_ in data:
        Problem(res.case, _vehicle(None)).simulate(res.start)
    print(f"  worker start (imports, kernels, one run per case): {time.process_time() - t0:.2f} CPU-s", flush=True)
    for k, (res, *_) in enumerate(data):
        payload = figures_payload(res, out / res.case.name, None, ("png",))
        t = time.process_time()
        done = figures_task(payload)
        print(f"  task {k + 1} {res.case.name:22s} {time.process_time() - t:5.2f} CPU-s, {len(done['files'])} files",
              flush=True)
    print(f"  all: {time.process_time() - t0:.2f} CPU-s; load average {os.getloadavg()[0]:.2f}")


def engine_tasks(data_file: Path, out: Path, repeat: int) -> None:
    """Run :func:`pipeline.case_job.figures_task` on every case of the pickle ``data_file`` on the job's
    engine (two local Dask workers with the job's warm-up), one task at a time, ``repeat`` rounds, writing
    into ``out``; print each task's CPU time in its worker (as the job's timeline has it), the workers' CPU
    time over the task (psutil: the task, unpickling its payload and Dask's threads), and this process's CPU
    time to send the task and take its result."""
    import cloudpickle  # noqa: F401  (the pickle's lambdas)
    import psutil

    from pipeline.case_job import figures_payload, figures_task
    from pipeline.engine import Engine

    data = pickle.loads(data_file.read_bytes())
    engine = Engine(workers=2, warm="pipeline.series:warm")
    try:
        t = time.perf_counter()
        engine.start()
        procs = [psutil.Process(p) for p in engine.worker_pids()]
        print(f"  engine start (2 workers, warm-up): {time.perf_counter() - t:.1f} s wall", flush=True)

        def workers_cpu() -> float:
            return sum(sum(p.cpu_times()[:2]) for p in procs)

        seen: set[int] = set()
        for rnd in range(repeat):
            own = whole = sent = 0.0
            for k, (res, *_) in enumerate(data):
                w0, m0 = workers_cpu(), time.process_time()
                payload = figures_payload(res, out / f"{rnd}" / res.case.name, None, ("png",))
                batch = engine.submit(figures_task, [payload], priority=-1)
                [done] = batch.gather()
                m1, w1 = time.process_time(), workers_cpu()
                timing = batch.timings[0]
                first = "  (the worker's first)" if timing.pid not in seen else ""
                seen.add(timing.pid)
                own, whole, sent = own + timing.cpu, whole + w1 - w0, sent + m1 - m0
                print(f"  task {k + 1} {res.case.name:22s} {timing.cpu:5.2f} CPU-s in the task, {w1 - w0:5.2f} in "
                      f"the workers, {m1 - m0:4.2f} here, {timing.duration:5.2f} s wall, worker {timing.pid}, "
                      f"{len(done['files'])} files{first}", flush=True)
            load = os.getloadavg()
            print(f"  round {rnd + 1}: the six tasks {own:.2f} CPU-s in the tasks, {whole:.2f} in the workers, "
                  f"{sent:.2f} here; load average {load[0]:.2f} {load[1]:.2f}", flush=True)
    finally:
        engine.close()


def timed(draw, plots, out: Path) -> tuple[float, int]:
    """CPU time [s] of ``draw`` with the module ``plots`` into ``out``, and the bytes written. The figure is
    built and written under the module's ``_gc_paused`` where it has one, as its ``case_figures`` and
    ``verification_figures`` do."""
    paused = getattr(plots, "_gc_paused", contextlib.nullcontext)
    t = time.process_time()
    with paused():
        paths = draw(plots, out)
    return time.process_time() - t, sum(p.stat().st_size for p in paths)


def main():
    """Time every figure type (see the module docstring for the options)."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--job", type=Path, help="an earlier `suspopt run --out DIR`: its verification figures too")
    ap.add_argument("--against", help="a git revision: also time its pipeline/plots.py, in turns")
    ap.add_argument("--repeat", type=int, default=1, help="draws of each figure per module (the minimum is kept)")
    ap.add_argument("--cases", default="", help="comma-separated cases (default: the shipped job's six)")
    ap.add_argument("--keep", type=Path, help="write the figures here (current/, REF/) to look at them")
    ap.add_argument("--data", type=Path, help="a pickle of the cases' figure data: read if it exists (no "
                                              "optimisation), else written")
    ap.add_argument("--worker", action="store_true", help="with --data FILE (written earlier): the case figure "
                                                          "tasks as a fresh engine worker runs them, and stop")
    ap.add_argument("--engine", action="store_true", help="with --data FILE (written earlier): the case figure "
                                                          "tasks on the job's two workers, one at a time, "
                                                          "--repeat rounds, and stop")
    args = ap.parse_args()
    if args.engine:
        if args.data is None or not args.data.exists():
            ap.error("--engine needs --data FILE written by an earlier run")
        with tempfile.TemporaryDirectory() as tmp:
            engine_tasks(args.data, args.keep or Path(tmp), args.repeat)
        return
    if args.worker:
        if args.data is None or not args.data.exists():
            ap.error("--worker needs --data FILE written by an earlier run")
        with tempfile.TemporaryDirectory() as tmp:
            worker_tasks(args.data, args.keep or Path(tmp))
        return
    from pipeline.config import load_config

    names = args.cases.split(",") if args.cases else list(load_config().cases)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        variants = {"current": load_plots(None, tmp)}
        if args.against:
            variants[args.against] = load_plots(args.against, tmp)
        root = args.keep or tmp
        dirs = {k: root / k.replace("/", "_") for k in variants}
        for d in dirs.values():
            d.mkdir(parents=True, exist_ok=True)
        print(f"optimising {len(names)} cases (load average {os.getloadavg()[0]:.2f})", flush=True)
        jobs = case_jobs(names, args.data) + (job_jobs(args.job) if args.job else [])
        for key, plots in variants.items():  # warm-up: fonts, caches
            jobs[0][2](plots, dirs[key])
        per_type: dict[str, dict[str, list]] = {}
        print(f"{'figure':24s} {'of':22s} " + " ".join(f"{k[:12]:>12s} {'kB':>6s}" for k in variants)
              + ("   ratio" if len(variants) > 1 else ""))
        for kind, what, draw in jobs:
            best = {}
            for _ in range(args.repeat):
                for key, plots in variants.items():
                    cpu, size = timed(draw, plots, dirs[key])
                    best[key] = min(best.get(key, (cpu, size)), (cpu, size))
            for key, (cpu, size) in best.items():
                per_type.setdefault(kind, {}).setdefault(key, []).append((cpu, size))
            cells = " ".join(f"{best[k][0]:12.2f} {best[k][1] / 1e3:6.0f}" for k in variants)
            ratio = f"  {best['current'][0] / best[args.against][0]:6.2f}" if args.against else ""
            print(f"{kind:24s} {what[:22]:22s} {cells}{ratio}", flush=True)
        print("\nper figure type, CPU-s summed over its figures (PNG size summed):")
        totals = {k: 0.0 for k in variants}
        for kind, by in per_type.items():
            cells = []
            for k in variants:
                cpu = sum(c for c, _ in by[k])
                totals[k] += cpu
                cells.append(f"{k}: {cpu:6.2f} s {sum(s for _, s in by[k]) / 1e3:7.0f} kB")
            ratio = (f"  ratio {sum(c for c, _ in by['current']) / sum(c for c, _ in by[args.against]):.2f}"
                     if args.against else "")
            print(f"  {kind:24s} " + "   ".join(cells) + ratio)
        line = "   ".join(f"{k}: {v:.1f} CPU-s" for k, v in totals.items())
        ratio = f", ratio {totals['current'] / totals[args.against]:.2f}" if args.against else ""
        load = os.getloadavg()
        print(f"  all {sum(len(v['current']) for v in per_type.values())} figures: {line}{ratio}; "
              f"load average {load[0]:.2f} {load[1]:.2f}")


if __name__ == "__main__":
    sys.exit(main())
