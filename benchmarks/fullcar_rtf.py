"""Cost of the full car against Bullet's own step (issue 19): the ISO 3888-1 double lane change at 1 kHz.

The headline is a ratio measured in one process, so that a busy neighbour on the shared machine slows the
two sides alike: after every block of the run (``VanSim.advance(n)``: joint and link states, rays, the one
compiled force call, force application, stepSimulation) the same number of bare ``stepSimulation`` calls
is timed on a second copy of the same URDF (no forces, so it falls freely: Bullet's own cost of the
model). Printed, each over several runs:

* step loop / bare step: the time inside ``VanSim.advance`` over the interleaved bare steps (target
  <= 2.5), with the median of the per-block ratios, which a short burst of load moves less;
* whole run / bare step: the wall time of ``run_manoeuvre`` (set-up, URDF, racing line, driver, sampling,
  the record) without the interleaved bare steps, over the bare cost of its steps (target <= 3.5);
* Bullet's step inside the run (``stepSimulation`` of the driven van, timed around each call in one more
  run, as the timers cost a few per cent of the loop: the applied forces, the brake motors and our code
  between the steps, which evicts Bullet's data from the caches, make it dearer than the free fall), and
  the rest of the step loop (the pybullet queries, force calls and the compiled forces) as the difference;
* the same two ratios in CPU time of the thread (``time.thread_time``): a neighbour that takes the core
  mid-block inflates the wall time of one side only, the CPU time of neither;
* the real-time factors.

With ``--reference`` it also times the reference step (``VanSim(reference_step=True)`` on a ray-cast
ground: rays, each tyre's force and aligning torque applied at its wheel, Bullet's velocity motors
steering) the same way, which shows what the fast step buys in the same process.

It then compares a 20 s ride run (``ride_iso8608``: 20 s of ISO 8608 road at 54 km/h on the heightfield,
five rays per wheel, 500 Hz samples, plus its run-in) with a lane change lengthened to the same simulated
time (``iso3888_1_dlc`` with a longer run-in) -- issue 18's target: the ride run takes no more wall time.
The two alternate, and the ratios per simulated second (wall and CPU time) are medians over the pairs.
Last, the step loop alone, block by block in turn on four vans: on the ride's heightfield with five points
per wheel (the tyre enveloping) and with one, on the lane change's plane, and on the heightfield with the
ride's 500 Hz samples taken inside the loop.

Run:  python benchmarks/fullcar_rtf.py [--runs N] [--dt 0.001] [--ride-only] [--reference]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import time

from fullcar_bullet import bullet_api, run_manoeuvre, runner
from fullcar_bullet._bullet import pb
from fullcar_bullet.sim import VanSim
from lumped.vehicle.description import load_vehicle
from lumped.vehicle.suspension_set import SuspensionSet

TARGET_LOOP = 2.5
TARGET_WHOLE = 3.5


def timed_run(vehicle, suspension, dt: float, bare: VanSim, reference: bool = False, inner: bool = False,
              python_loop: bool = False) -> dict:
    """One DLC with the bare steps interleaved: simulated time [s], wall time of the run without the bare
    steps [s], time inside ``VanSim.advance`` [s], time of the bare steps [s] and the per-block ratios, and
    the same in CPU time of the thread [s]; ``reference`` runs the reference step (see the module doc);
    ``python_loop`` the fast step through pybullet's Python functions (the path where its C API's client
    handle is not found, ``fullcar_bullet.bullet_api``); ``inner`` also times Bullet's step inside the run (a
    timer around each Python ``stepSimulation`` call, which itself costs a few per cent of the step loop, so
    the headline runs go without it; the compiled blocks on the C API have no such call, so it goes with
    ``python_loop``). ``vehicle``: the vehicle; ``suspension``: the set; ``dt``: physics step [s]; ``bare``:
    the van whose bare steps are timed."""
    spent, bare_t, ratios, inside = [0.0], [0.0], [], [0.0]
    spent_cpu, bare_cpu = [0.0], [0.0]
    original = VanSim.advance
    step, cid = pb.stepSimulation, bare.cid
    perf, cpu = time.perf_counter, time.thread_time

    def timed_step(*args, **kwargs):
        t0 = perf()
        step(*args, **kwargs)
        inside[0] += perf() - t0

    def advance(self, n, ground_velocity=None):
        c0, t0 = cpu(), perf()
        original(self, n, ground_velocity)
        c1, t1 = cpu(), perf()
        for _ in range(n):
            step(physicsClientId=cid)
        c2, t2 = cpu(), perf()
        spent[0] += t1 - t0
        bare_t[0] += t2 - t1
        spent_cpu[0] += c1 - c0
        bare_cpu[0] += c2 - c1
        ratios.append((t1 - t0) / (t2 - t1))

    VanSim.advance = advance
    direct_client = bullet_api.direct_client
    if python_loop:
        bullet_api.direct_client = lambda *args: None
    if inner:
        pb.stepSimulation = timed_step
    sim_of = runner._Context.sim
    if reference:
        def reference_sim(self, **kw):
            kw["ground"] = dataclasses.replace(kw.get("ground") or self.ground(), ray_cast=True)
            return VanSim(self.vehicle, self.suspension, self.dt,
                          rays_per_wheel=self.m["simulation"]["rays_per_wheel"], reference_step=True, **kw)

        runner._Context.sim = reference_sim
    direct = []
    original_sim = VanSim.__init__

    def init(self, *a, **kw):
        original_sim(self, *a, **kw)
        direct.append(self._const.direct is not None)

    VanSim.__init__ = init
    try:
        c0, t0 = cpu(), perf()
        rec = run_manoeuvre("iso3888_1_dlc", suspension, vehicle=vehicle, dt=dt)
        wall = perf() - t0 - bare_t[0]
        wall_cpu = cpu() - c0 - bare_cpu[0]
    finally:
        VanSim.advance = original
        VanSim.__init__ = original_sim
        bullet_api.direct_client = direct_client
        pb.stepSimulation = step
        runner._Context.sim = sim_of
    return {"direct": bool(direct) and all(direct), "sim": float(rec.t[-1] - rec.t[0]), "wall": wall, "loop": spent[0],
            "bare": bare_t[0],
            "inner": inside[0], "block_ratio": statistics.median(ratios), "wall_cpu": wall_cpu,
            "loop_cpu": spent_cpu[0], "bare_cpu": bare_cpu[0]}


def ride_against_lane_change(vehicle, suspension, dt: float, runs: int) -> None:
    """Print the wall and CPU time of the 20 s ride run and of a lane change of the same simulated length,
    each per simulated second, with their ratios. The two alternate (ride, lane change, ride, ...) so that a
    change of the machine's load falls on both; the ratios are medians over the pairs. ``vehicle``: the
    vehicle; ``suspension``: the set; ``dt``: physics step [s]; ``runs``: pairs of runs."""
    from fullcar_bullet import load_manoeuvre

    ride = load_manoeuvre("ride_iso8608")
    dlc = load_manoeuvre("iso3888_1_dlc").to_dict()
    speed = dlc["speed"]["entry_kmh"] / 3.6
    run_manoeuvre(ride, suspension, vehicle=vehicle, dt=dt, shorten=0.2)  # warm-up
    simulated = float(run_manoeuvre(ride, suspension, vehicle=vehicle, dt=dt).t[-1])
    # the lane change gets the run-in that makes it as long in simulated time as the ride
    dlc["course"]["run_in_m"] = max(60.0, dlc["course"]["run_in_m"] + speed * (simulated - 10.2))
    run_manoeuvre(dlc, suspension, vehicle=vehicle, dt=dt, shorten=0.2)
    per = {"ride": [], "lane change": []}  # (simulated [s], wall [s], CPU [s]) per run
    for _ in range(runs):
        for label, m in (("ride", ride), ("lane change", dlc)):
            w0, c0 = time.perf_counter(), time.process_time()
            rec = run_manoeuvre(m, suspension, vehicle=vehicle, dt=dt)
            per[label].append((float(rec.t[-1] - rec.t[0]), time.perf_counter() - w0, time.process_time() - c0))
    print(f"ride (ride_iso8608) against the lane change, same simulated time, dt = {dt * 1e3:g} ms, {runs} pairs "
          f"(load average {' '.join(f'{x:.1f}' for x in os.getloadavg())})")
    for label, rs in per.items():
        sim, wall, cpu = (statistics.median(r[i] for r in rs) for i in range(3))
        print(f"  {label:12s} {sim:6.2f} s simulated in {wall:6.2f} s wall (RTF {sim / wall:5.1f}), "
              f"{cpu:6.2f} s CPU; per simulated second {wall / sim * 1e3:6.1f} ms wall, {cpu / sim * 1e3:6.1f} ms CPU")
    for i, what in ((1, "wall"), (2, "CPU")):
        ratio = statistics.median((a[i] / a[0]) / (b[i] / b[0]) for a, b in zip(per["ride"], per["lane change"]))
        print(f"  ride / lane change per simulated second, {what:4s} time: {ratio:.2f} (median of the pairs); "
              f"target <= 1: {'met' if ratio <= 1.0 else 'NOT met'}")


def ride_step_costs(vehicle, suspension, dt: float, blocks: int = 1500) -> None:
    """Print the CPU time of the step loop (``VanSim.advance`` of 10 steps at 15 m/s, straight on) on the ride's
    heightfield with five points per wheel (the ride's tyre enveloping) and with one, against the plane of
    the lane change, and on the heightfield with the ride's 500 Hz samples: the vans advance in turn, block
    by block, in one process. ``vehicle``: the vehicle; ``suspension``: the set; ``dt``: physics step [s];
    ``blocks``: blocks per van."""
    from fullcar_bullet import load_manoeuvre
    from fullcar_bullet.runner import ride_road, ride_stretch
    from fullcar_bullet.sim import Ground
    from fullcar_bullet.world import road_heightfield

    m = load_manoeuvre("ride_iso8608")
    road, stretch = ride_road(m, vehicle), ride_stretch(m)
    half = 0.5 * vehicle.geometry.track_rear + 1.0
    hf = road_heightfield(road, stretch.x_road - 4.0, stretch.x_road + road.length, -half, half,
                          vehicle.geometry.track_rear, dx=m["simulation"]["road_dx_m"],
                          dy=m["simulation"]["road_dy_m"], s0=stretch.x_road)
    cases = {"plane, 1 point per wheel (lane change)": (Ground(), 1, False),
             "heightfield, 5 points per wheel": (Ground(hf), 5, False),
             "heightfield, 1 point per wheel": (Ground(hf), 1, False),
             "heightfield, 5 points, 500 Hz samples (ride)": (Ground(hf), 5, True)}
    sims = {}
    try:
        for label, (ground, rays, sampled) in cases.items():
            sims[label] = VanSim(vehicle, suspension, dt, ground=ground, rays_per_wheel=rays,
                                 start=(stretch.x_road - 2.0, 0.0, 0.0), speed=15.0)
            if sampled:
                sims[label].record_samples(int(round(m["simulation"]["sample_dt_s"] / dt)))
        cpu = {label: [] for label in sims}
        for _ in range(blocks):
            for label, sim in sims.items():
                c0 = time.process_time()
                sim.set_controls(0.0, 0.0, 400.0, 0.0)
                sim.advance(10)
                if sim.samples is not None and sim.samples.n >= 125:
                    sim.take_samples()
                cpu[label].append(time.process_time() - c0)
    finally:
        for sim in sims.values():
            sim.close()
    plane = statistics.mean(next(iter(cpu.values())))
    print(f"step loop per 10-step block, CPU time, mean of {blocks} blocks each "
          f"(load average {' '.join(f'{x:.1f}' for x in os.getloadavg())})")
    for label, c in cpu.items():
        print(f"  {label:46s} {statistics.mean(c) * 1e3:6.3f} ms  ({statistics.mean(c) / plane:5.3f} x the plane)")


def main(argv=None) -> None:
    """Print the figures; ``argv``: the command-line arguments (None: ``sys.argv``)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--dt", type=float, default=1e-3)
    ap.add_argument("--ride-only", action="store_true", help="only the ride against the lane change")
    ap.add_argument("--reference", action="store_true", help="also time the reference step")
    args = ap.parse_args(argv)
    print(f"load average before: {' '.join(f'{x:.1f}' for x in os.getloadavg())}")
    vehicle = load_vehicle()
    suspension = SuspensionSet()
    if args.ride_only:
        ride_against_lane_change(vehicle, suspension, args.dt, args.runs)
        ride_step_costs(vehicle, suspension, args.dt)
        return
    bare = VanSim(vehicle, suspension, args.dt, speed=22.2)
    try:
        timed_run(vehicle, suspension, args.dt, bare)  # warm-up (imports, kernels from the cache)
        runs = [timed_run(vehicle, suspension, args.dt, bare) for _ in range(args.runs)]
        py_runs = [timed_run(vehicle, suspension, args.dt, bare, python_loop=True) for _ in range(args.runs)]
        split = timed_run(vehicle, suspension, args.dt, bare, inner=True, python_loop=True)
        if args.reference:
            timed_run(vehicle, suspension, args.dt, bare, reference=True)  # warm-up of the rays' kernel
            ref = [timed_run(vehicle, suspension, args.dt, bare, reference=True, inner=True) for _ in range(args.runs)]
    finally:
        bare.close()
    med = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
    loop = statistics.median(r["loop"] / r["bare"] for r in runs)
    whole = statistics.median(r["wall"] / r["bare"] for r in runs)
    inner = split["inner"] / split["bare"]
    steps = med["sim"] / args.dt
    print(f"ISO 3888-1 DLC at 80 km/h, dt = {args.dt * 1e3:g} ms, {med['sim']:.2f} s simulated, "
          f"median of {args.runs} runs")
    print(f"  step loop / bare stepSimulation    {loop:5.2f}  (median per-block ratio {med['block_ratio']:.2f}; "
          f"target <= {TARGET_LOOP}: {'met' if loop <= TARGET_LOOP else 'NOT met'})")
    print(f"  whole run_manoeuvre / bare         {whole:5.2f}  (target <= {TARGET_WHOLE}: "
          f"{'met' if whole <= TARGET_WHOLE else 'NOT met'})")
    loop_cpu = statistics.median(r["loop_cpu"] / r["bare_cpu"] for r in runs)
    whole_cpu = statistics.median(r["wall_cpu"] / r["bare_cpu"] for r in runs)
    print(f"  the same in CPU time of the thread (not slowed by a neighbour taking the core): step loop / bare "
          f"{loop_cpu:5.2f}, whole run / bare {whole_cpu:5.2f}")
    if all(r["direct"] for r in runs):
        print("  (the blocks compiled on pybullet's C API, fullcar_bullet.bullet_api)")
    else:
        print("  (the C API's client handle was NOT found: the Python loop ran)")
    py = {k: statistics.median(r[k] / r[base] for r in py_runs)
          for k, base in (("loop", "bare"), ("wall", "bare"), ("loop_cpu", "bare_cpu"), ("wall_cpu", "bare_cpu"))}
    print(f"  the Python loop of pybullet calls (where the handle is not found), same process: step loop / bare "
          f"{py['loop']:5.2f} (CPU {py['loop_cpu']:5.2f}), whole run / bare {py['wall']:5.2f} "
          f"(CPU {py['wall_cpu']:5.2f})")
    split_loop = split["loop"] / split["bare"]
    print(f"  of its step loop (one more run, with a timer around each stepSimulation: {split_loop:5.2f} x bare): "
          f"Bullet's step in the run {inner:5.2f} x bare, the rest {split_loop - inner:5.2f} x bare")
    for name, key in (("whole run_manoeuvre", "wall"), ("step loop", "loop"), ("bare stepSimulation", "bare")):
        print(f"  {name:22s} RTF {med['sim'] / med[key]:6.1f}  ({1e6 * med[key] / steps:6.1f} us/step)")
    if args.reference:
        r_loop = statistics.median(r["loop"] / r["bare"] for r in ref)
        r_inner = statistics.median(r["inner"] / r["bare"] for r in ref)
        r_whole = statistics.median(r["wall"] / r["bare"] for r in ref)
        print(f"  reference step: step loop / bare {r_loop:5.2f} (Bullet's step {r_inner:5.2f}, the rest "
              f"{r_loop - r_inner:5.2f}), whole run / bare {r_whole:5.2f}")
    ride_against_lane_change(vehicle, suspension, args.dt, args.runs)
    ride_step_costs(vehicle, suspension, args.dt)
    print(f"load average after: {' '.join(f'{x:.1f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
