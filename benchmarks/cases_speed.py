"""Wall time of the six optimisation cases and their 40 x 40 objective landscapes (issues 4 and 15).

Targets: each case, with its global stage (a 7 x 7 grid of designs, then SLSQP from the start and from
the best grid points), under 3 s on one core after the one-time compilation; the landscape of a case
under 5 s (it may use both cores: the sweep is parallel over designs). Every case is run once first to
compile and warm the caches, then timed; the case runs on one thread (numba.set_num_threads(1)), the
landscape with all the threads numba started with; the landscape's CPU time (both threads) is printed beside
its wall time, with the load average, as the figure that a busy neighbour does not inflate.
``benchmarks/optima.py`` compares the methods.
Baseline in the same process: the same SLSQP run on the plain solve_ivp reference model for one
quarter-car case (one objective evaluation, extrapolated by the number of evaluations the compiled run
needed).

Then, per case, the CPU time of scoring a landscape's designs (four batches of 32 of its grid, simulated once)
one by one (``Objective.__call__``, as before issue 19) and in batches (``Objective.evaluate_batch``, what the
landscapes do now), in turns in the same process, with a check that both give the same bits.

With ``--job [--against REV] [--rounds N]`` it measures instead what ``suspopt run`` spends on the six cases:
each case as the job runs it (its 40 x 40 landscape as the global stage, then the local searches; hc_roll given
hc_nonlinear's result), CPU-s per case after a warm-up pass, in a process of its own per round; with
``--against`` the same in turns with the code of the git revision REV (exported to a temporary folder, its
kernels compiled there in a first round), with the ratio of the medians, the load average, and whether both
give the same bits (a fingerprint of every landscape value and term, every evaluation, run and iteration of the
searches and every array of the start and optimum responses).

Run:  python benchmarks/cases_speed.py
      python benchmarks/cases_speed.py --job --against main --rounds 3
"""

from __future__ import annotations

import hashlib
import json
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import numba
import numpy as np

from lumped.models import quarter_car
from lumped.study import cases
from lumped.study.objectives import ObjectiveContext


def main():
    names = cases.paper_cases()
    all_threads = numba.get_num_threads()
    results = {}
    for name in names:  # warm-up / compile
        results[name] = cases.run_case(name, previous=results.get("hc_nonlinear"))
    rows = []
    for name in names:
        numba.set_num_threads(1)
        t0 = time.perf_counter()
        r = cases.run_case(name, previous=results.get("hc_nonlinear") if name == "hc_roll" else None)
        t_case = time.perf_counter() - t0
        results[name] = r
        numba.set_num_threads(all_threads)
        t0, c0 = time.perf_counter(), time.process_time()
        land = cases.landscape(r, n=40)
        t_land, c_land = time.perf_counter() - t0, time.process_time() - c0
        o = r.optimisation
        rows.append((name, t_case, len(o.evaluations), t_land, c_land, land.failed, o.x))
    print(f"{'case':22s} {'case s':>7s} {'sims':>5s} {'landscape 40x40 s':>18s} {'CPU s':>6s} {'failed':>6s}  optimum")
    for name, tc, ne, tl, cl, nf, x in rows:
        print(f"{name:22s} {tc:7.2f} {ne:5d} {tl:18.2f} {cl:6.2f} {nf:6d}  {np.round(x, 4).tolist()}")
    print(f"six landscapes: {sum(r[3] for r in rows):.2f} s wall, {sum(r[4] for r in rows):.2f} CPU-s; load average "
          f"{' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    print(f"targets: case with its global stage < 3 s on one thread (hc_roll includes re-evaluating "
          f"hc_nonlinear's optimum), landscape < 5 s on {all_threads} threads")
    objective_in_batches(results)
    # baseline: one solve_ivp evaluation of the qc_linear_random objective
    r = results["qc_linear_random"]
    p = r.problem.params(r.x)
    t0 = time.perf_counter()
    ref = quarter_car.simulate_reference(p, r.problem.inputs[0], rtol=1e-6, atol=1e-9)
    r.objective(ref, ObjectiveContext(t_cut=r.case.transient_cut))
    t_ref = time.perf_counter() - t0
    n = len(r.optimisation.evaluations)
    compiled = next(tc for name, tc, *_ in rows if name == "qc_linear_random")
    print(f"baseline: solve_ivp objective evaluation {t_ref:.2f} s; x {n} evaluations = {t_ref * n:.0f} s "
          f"for qc_linear_random, {t_ref * n / compiled:.0f}x the compiled case run")


def objective_in_batches(results, rounds: int = 3):
    """CPU time per design of scoring a landscape's simulated designs one by one and in batches, in turns.

    ``results``: {case name: its CaseResult}; ``rounds``: timed rounds of each.
    """
    print(f"{'case':22s} {'score one by one ms':>20s} {'in batches ms':>14s} {'ratio':>6s}  same bits")
    for name, r in results.items():
        land = cases.Landscape(("a", "b"), *(np.linspace(lo, hi, 40) for lo, hi in r.case.design.bounds[:2]),
                               np.zeros((40, 40)), {}, 0, 0.0, np.asarray(r.x))
        xs = land.points()[::12][:4 * cases.LANDSCAPE_BATCH]
        batches = [[x for x in r.problem.simulate_batch(xs[i:i + cases.LANDSCAPE_BATCH])
                    if not isinstance(x, Exception)] for i in range(0, len(xs), cases.LANDSCAPE_BATCH)]
        n = sum(map(len, batches))
        for b in batches:  # the linear runs' outputs are computed on first use: both timings find them done
            r.objective.evaluate_batch(b, r.context)
        one = many = 0.0
        for _ in range(rounds):
            c0 = time.process_time()
            a = [r.objective(x, r.context) for b in batches for x in b]
            c1 = time.process_time()
            b_ = [v for b in batches for v in r.objective.evaluate_batch(b, r.context)]
            c2 = time.process_time()
            one, many = one + c1 - c0, many + c2 - c1
        same = all(u[0] == v[0] and u[1] == v[1] for u, v in zip(a, b_))
        print(f"{name:22s} {one / rounds / n * 1e3:20.3f} {many / rounds / n * 1e3:14.3f} {many / one:6.2f}  {same}")
    print(f"load average {' '.join(f'{v:.2f}' for v in os.getloadavg())}")


def _digest(*parts) -> str:
    h = hashlib.sha1()
    for p in parts:
        h.update(np.ascontiguousarray(p).tobytes() if isinstance(p, np.ndarray) else repr(p).encode())
    return h.hexdigest()


def _strip(d):
    """``d`` without its wall times (the only part of a case's result that differs between runs)."""
    if isinstance(d, dict):
        return {k: _strip(v) for k, v in d.items() if "wall_time" not in k and k != "timings_s"}
    if isinstance(d, (list, tuple)):
        return [_strip(v) for v in d]
    return d


def job_cases() -> dict:
    """The six cases as ``suspopt run`` runs them, twice (the first pass loads or compiles the kernels): the
    second pass's CPU-s per case, and a fingerprint of each case's results."""
    from lumped.vehicle.description import load_vehicle

    vehicle = load_vehicle()
    names = cases.paper_cases()
    for timed in (False, True):
        results, cpu, prints = {}, {}, {}
        for name in names:
            case = cases.load_case(name)
            c0 = time.process_time()
            r = cases.run_case(case, vehicle=vehicle, previous=results.get(case.previous), landscape_n=40)
            cpu[name] = time.process_time() - c0
            results[name] = r
            if timed:
                land, o = r.landscape, r.optimisation
                responses = [(k, resp[k]) for resp in (r.start_response, r.optimum_response)
                             for k in sorted(resp.names)]
                prints[name] = _digest(land.value, *(land.terms[k] for k in sorted(land.terms)),
                                       [(tuple(map(float, e.x)), e.value, e.terms) for e in o.evaluations],
                                       _strip(r.to_dict()), *(a for _, a in responses), [k for k, _ in responses])
    return {"cpu": cpu, "fingerprint": prints, "load": os.getloadavg()}


def _child(tree: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    out = subprocess.run([sys.executable, __file__, "--child"], env=env, cwd=tree, check=True, capture_output=True,
                         text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def _export(rev: str, root: Path, into: Path) -> Path:
    """The tree of git revision ``rev`` of the repository at ``root``, written into the folder ``into``."""
    archive = subprocess.run(["git", "-C", str(root), "archive", "--format=tar", rev], check=True,
                             capture_output=True).stdout
    with tempfile.TemporaryFile() as f:
        f.write(archive)
        f.seek(0)
        with tarfile.open(fileobj=f) as tar:
            tar.extractall(into, filter="data")
    return into


def job_comparison(against: str | None, rounds: int) -> None:
    """Print the six cases' CPU-s per round, this tree and (in turns) the revision ``against``, and whether their
    results are the same bits.

    ``against``: a git revision or None; ``rounds``: processes per tree.
    """
    root = Path(__file__).resolve().parents[1]
    with tempfile.TemporaryDirectory() as tmp:
        trees = {"this tree": root}
        if against:
            trees[against] = _export(against, root, Path(tmp))
            _child(trees[against])  # its kernels compiled into the exported tree's caches, not timed
        runs: dict[str, list] = {k: [] for k in trees}
        for i in range(rounds):
            for label, tree in trees.items():
                runs[label].append(_child(tree))
                r = runs[label][-1]
                print(f"round {i + 1} {label:>12s}: {sum(r['cpu'].values()):6.2f} CPU-s  "
                      f"({' '.join(f'{v:.2f}' for v in r['cpu'].values())})  load average "
                      f"{' '.join(f'{v:.2f}' for v in r['load'])}", flush=True)
    names = list(runs["this tree"][0]["cpu"])
    print(f"{'case':22s} " + " ".join(f"{k + ' CPU-s':>18s}" for k in trees) + ("   ratio" if against else ""))
    med = {k: {n: statistics.median(r["cpu"][n] for r in v) for n in names} for k, v in runs.items()}
    for n in names + ["all six"]:
        vals = [sum(m.values()) if n == "all six" else m[n] for m in med.values()]
        print(f"{n:22s} " + " ".join(f"{v:18.2f}" for v in vals) + (f"   {vals[0] / vals[1]:.2f}" if against else ""))
    if against:
        same = all(r["fingerprint"] == runs[against][0]["fingerprint"] for v in runs.values() for r in v)
        print(f"(medians of {rounds} rounds; the same bits as {against}: {same})")


if __name__ == "__main__":
    if "--child" in sys.argv:
        print(json.dumps(job_cases()))
    elif "--job" in sys.argv:
        args = sys.argv[1:]
        rev = args[args.index("--against") + 1] if "--against" in args else None
        job_comparison(rev, int(args[args.index("--rounds") + 1]) if "--rounds" in args else 2)
    else:
        main()
