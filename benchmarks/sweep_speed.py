"""Speed of design sweeps on the Dask engine (issue 21).

A sweep of 10^4 designs of the quarter car with the nonlinear damper (case 3, qc_nonlinear_damper: 20 s of
ISO 8608 class C road at 15 m/s, RK4 at 1 kHz; a 100 x 100 grid of the spring and damper scale factors) on a
local cluster of 1 and of 2 worker processes (tasks of about a second of work each), against, measured in
the same run on one core:

* the rates of ``benchmarks/lumped_speed.py`` for the same model (simulation only, and simulation plus
  that benchmark's two metrics), and
* the one-core rate of the sweep's own per-design work (simulation, every objective term and the full ride
  metrics: ISO 2631 r.m.s./VDV/MTVV/crest factor, tyre force range, dynamic load coefficient, travel), in
  this process, without the engine.

It also measures the CPU time per design of lumped_speed.py's sims+metrics and of the sweep's own work in
turns in this process (their ratio is the one-core part of the target, least disturbed by other load), and
runs the sweep's work in 1 and 2 plain processes at once (no Dask), the machine's own scaling.

The cluster's rate is given by three clocks: the sweep proper (the first task's start to the last task's end
in the workers), the engine's map (from sending the tasks to the last result gathered) and from the engine's
start on (the cluster, the workers' warm-up from the kernel cache, the probe that sizes the tasks). The target
is judged on the sweep proper, because the one-core rates it is compared with leave their own compilation
and set-up out too; the start is a fixed cost of a few seconds per sweep, whatever its size.

Target (issue 21): the cluster's designs/s >= 0.9 x workers x lumped_speed.py's one-core sims+metrics rate;
the scheduling overhead per task (the gap between one task's end and the next task's start on the same
worker) < 5 % of the task time. The machine is shared: the load average is printed before and after.

Run:  python benchmarks/sweep_speed.py            (takes a few minutes)
"""

from __future__ import annotations

import importlib.util
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")  # the one-core measurements in this process


def _lumped_speed():
    spec = importlib.util.spec_from_file_location("lumped_speed", Path(__file__).with_name("lumped_speed.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _lumped_case():
    """lumped_speed.py's nonlinear quarter car on its road: (module, params, road input)."""
    from lumped.excitation import ISO8608Road, inputs
    from lumped.models import quarter_car as qc
    from lumped.vehicle.description import load_vehicle

    ls = _lumped_speed()
    vehicle = load_vehicle()
    road = ISO8608Road("C", ls.SPEED * ls.DURATION + 50.0, seed=7, track_width=vehicle.geometry.track_rear)
    left = inputs.from_road(road, ls.SPEED, ls.DURATION, ls.DT, "left",
                            envelope_length=vehicle.tyre_contact_length("rear"))
    return ls, qc.QuarterCarParams.from_vehicle(vehicle, "linear", "nonlinear"), left


def one_core_rates() -> dict[str, float]:
    """Designs/s on one core: lumped_speed.py's simulation and simulation + metrics of the nonlinear quarter car."""
    from lumped.models import quarter_car as qc

    ls, p, left = _lumped_case()
    sim_mean, sim_median, _ = ls.rate(lambda: qc.simulate(p, left))
    obj_mean, _, _ = ls.rate(lambda: ls.metrics(qc.simulate(p, left), False))
    return {"sim": sim_mean, "sim_median": sim_median, "sim_metrics": obj_mean}


def cpu_per_design(cfg, rounds: int = 3, n: int = 200) -> list[tuple[float, float]]:
    """CPU seconds per design of lumped_speed.py's sims+metrics and of the sweep's own work, measured in turns
    (``rounds`` times, ``n`` sweep designs a turn) in this process: the ratio of the two is what the target
    compares, and CPU time and turns keep the other engineers' load out of it as far as one can."""
    from lumped.models import quarter_car as qc
    from pipeline.sweep import _specs, sweep_batch

    ls, p, left = _lumped_case()
    specs, _, _ = _specs(cfg)
    xs = cfg.designs()
    sweep_batch({"key": "cpu", "spec": specs[0], "x": xs[:8]})
    ls.metrics(qc.simulate(p, left), False)
    out = []
    for k in range(rounds):
        t0, calls = time.process_time(), 0
        while time.process_time() - t0 < 0.4 * n * 2e-3:  # about as long as the sweep's turn
            ls.metrics(qc.simulate(p, left), False)
            calls += 1
        lumped = (time.process_time() - t0) / calls
        t0 = time.process_time()
        sweep_batch({"key": "cpu", "spec": specs[0], "x": xs[k * n:(k + 1) * n]})
        out.append((lumped, (time.process_time() - t0) / n))
    return out


def sweep_one_core(cfg, n: int = 400) -> float:
    """Designs/s of the sweep's own task function on ``n`` designs in this process (one thread)."""
    from pipeline.sweep import _specs, sweep_batch

    specs, _, _ = _specs(cfg)
    xs = cfg.designs()[:n]
    sweep_batch({"key": "bench", "spec": specs[0], "x": xs[:8]})  # context and compilation
    t0 = time.perf_counter()
    sweep_batch({"key": "bench", "spec": specs[0], "x": xs})
    return n / (time.perf_counter() - t0)


def _plain_worker(n: int) -> tuple[float, float, float]:
    """One plain process of :func:`plain_processes`: (start, end, designs/s) of ``n`` designs."""
    from pipeline.sweep import sweep_from_dict

    cfg = sweep_from_dict(SWEEP, "benchmark")
    sweep_one_core(cfg, 8)  # compile (from the cache) before the timed part
    t0 = time.time()
    rate = sweep_one_core(cfg, n)
    return t0, time.time(), rate


def plain_processes(workers: int, n: int = 400) -> float:
    """Designs/s of the sweep's own work in ``workers`` plain processes at once, without Dask.

    The machine's own scaling: if two processes that share nothing already run slower each than one alone
    (shared host cores, memory bandwidth), no scheduler can reach ``workers`` x the one-core rate.
    """
    import multiprocessing as mp

    with mp.get_context("spawn").Pool(workers) as pool:
        runs = pool.map(_plain_worker, [n] * workers)
    return sum(rate for _, _, rate in runs)


SWEEP = {"schema": "suspopt.sweep/1", "case": "qc_nonlinear_damper", "figures": False,
         "design": {"sampling": "grid", "grid_points": 100}}


def main():
    from pipeline.engine import cores
    from pipeline.sweep import run_sweep, sweep_from_dict

    print(f"load average before: {os.getloadavg()}; cores: {cores()}")
    cfg = sweep_from_dict(SWEEP, "benchmark")
    rates = one_core_rates()
    own = sweep_one_core(cfg)
    print(f"one core: lumped_speed.py nonlinear quarter car {rates['sim']:.0f} sims/s (median "
          f"{rates['sim_median']:.0f}), {rates['sim_metrics']:.0f} sims+metrics/s; the sweep's own work {own:.0f} "
          f"designs/s ({own / rates['sim_metrics']:.2f} x lumped_speed.py's sims+metrics)")
    turns = cpu_per_design(cfg)
    print("one core, CPU time per design in turns, lumped_speed.py sims+metrics / the sweep's own work: " + ", ".join(
        f"{1e3 * a:.2f} / {1e3 * b:.2f} ms ({a / b:.2f})" for a, b in turns))
    plain = {w: plain_processes(w) for w in (1, 2)}
    print("the same work in plain processes at once, without Dask: " + ", ".join(
        f"{w} x {plain[w] / w:.0f} designs/s ({plain[w] / (w * own):.2f} of {w} x the sweep's one core, "
        f"{plain[w] / (w * rates['sim_metrics']):.2f} of {w} x lumped_speed.py's sims+metrics)" for w in plain))
    print(f"load average: {os.getloadavg()}")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for workers in (1, 2):
            doc = run_sweep(cfg, Path(tmp) / f"w{workers}", workers=workers)
            s = doc["scheduling"]
            rows.append((workers, doc["rate_designs_per_s"], doc["rate_map_designs_per_s"],
                         doc["rate_with_engine_start_designs_per_s"], doc["batch_size"], doc["batches"],
                         doc["timings_s"]["engine_start"], s["mean_task_s"], s["mean_gap_s"], s["gap_fraction"],
                         s["cpu_s"] / doc["points"], s["cpu_fraction"]))
            print(f"  {workers} workers done; load average {os.getloadavg()}")
    print(f"\nsweep of {cfg.n_designs} designs (20 s road at 1 kHz), local Dask cluster; designs/s of the sweep proper "
          "(first task start to last task end: the target's figure), over the engine's map (sending the tasks, "
          "gathering the results) and from the engine's start on")
    print(f"{'workers':>7s} {'designs/s':>10s} {'vs w x lumped_speed sim+metrics':>32s} {'vs w x own one-core':>20s} "
          f"{'map':>6s} {'w/ start':>8s} {'(ratio)':>7s} {'batch':>6s} {'tasks':>6s} {'start [s]':>9s} "
          f"{'task [s]':>9s} {'gap [ms]':>9s} {'gap/task':>9s} {'CPU/design':>10s} {'CPU/wall':>8s}")
    for w, rate, rmap, rstart, bs, nb, start, task, gap, frac, cpu, share in rows:
        print(f"{w:7d} {rate:10.0f} {rate / (w * rates['sim_metrics']):32.2f} {rate / (w * own):20.2f} {rmap:6.0f} "
              f"{rstart:8.0f} {rstart / (w * rates['sim_metrics']):7.2f} {bs:6d} {nb:6d} {start:9.1f} {task:9.2f} "
              f"{1e3 * gap:9.1f} {100 * frac:8.2f} % {1e3 * cpu:7.2f} ms {share:8.2f}")
    lumped_cpu = min(a for a, _ in turns)
    print("CPU/design: the workers' CPU time per design (against lumped_speed.py's sims+metrics CPU time per design "
          f"in turns above, best {1e3 * lumped_cpu:.2f} ms: " + ", ".join(
              f"{r[0]} workers {lumped_cpu / r[10]:.2f}" for r in rows) + "); CPU/wall: the share of the tasks' "
          "wall time their workers had a core (below 1 when other processes share the cores)")
    print(f"\nlumped_speed.py's sims/s (simulation alone): {rates['sim']:.0f}; the cluster with {rows[-1][0]} workers "
          f"reaches {rows[-1][1] / (rows[-1][0] * rates['sim']):.2f} x workers x that (the sweep also computes every "
          "objective term and the full ride metrics per design)")
    w, rate = rows[-1][0], rows[-1][1]
    print(f"against the machine's own {w}-process rate (plain processes, no Dask): {rate / plain[w]:.2f}")
    print("targets: designs/s >= 0.9 x workers x lumped_speed.py's one-core sims+metrics/s; gap/task < 5 %")
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
