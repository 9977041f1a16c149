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

Run:  python benchmarks/cases_speed.py
"""

from __future__ import annotations

import os
import time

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


if __name__ == "__main__":
    main()
