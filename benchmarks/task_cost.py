"""CPU cost of the default job's full-car tasks, whole, as a worker runs them (issue 19: the warm
`suspopt run` in 45 s).

Each task is :func:`pipeline.series.run_recorded` of the task dict the job builds (``pipeline.job``: the
manoeuvre, the set, the vehicle file, the load state, the step, the MCAP path), so the figure includes
what a worker pays around the simulation: loading the vehicle, the set-up, the racing line, the driver,
the sampling, the MCAP record and the summary. The default job runs 24 of them: the double lane change,
the fishhook and the combined scenario for each of four sets in the empty van, and the ISO 8608 ride for
each set in each of the three load states. The kernels are warmed first (``pipeline.series.warm`` and one
run of each kind), then the kinds run in turns, ``--repeats`` times, and the medians of the process's
CPU time (``time.process_time``) are printed per kind, with the 24 tasks' sum (four sets: each kind's
median times its count in the job). Every run computes its racing line anew (in the job only a worker's
first lane change and first combined run do), so the sum is an upper bound of the job's. To compare with
another checkout, run this file with ``PYTHONPATH`` set to that checkout, alternating.

``--sets`` names the sets (the fixed ones of the default job: "initial" and "initial, linearised"; the
others are case optima and need the cases). ``--check FILE`` also compares every array of the records
(the in-memory record and the MCAP read back) and every number of the summaries with FILE, written by an
earlier run of the same command where FILE does not exist: the bit-identity check of a change.
``--profile KIND`` prints the cProfile of one task of that kind (cProfile inflates Python about 2x: use
the CPU times for the figures).

Run:  python benchmarks/task_cost.py [--repeats N] [--kinds dlc,fishhook,combined,ride] [--check FILE]
      [--profile KIND]
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pickle
import pstats
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

KINDS = {"dlc": ("iso3888_1_dlc", ("empty",), 4), "fishhook": ("fishhook", ("empty",), 4),
         "combined": ("combined", ("empty",), 4), "ride": ("ride_iso8608", ("empty", "half", "gvw"), 4)}

# the default job's fixed sets (pipeline/data/default_run.toml): (front, rear) as (spring, damper)
FIXED_SETS = {"initial": (("linear", "nonlinear"), ("nonlinear", "nonlinear")),
              "initial, linearised": (("linear", "linear"), ("linear", "linear"))}


def load() -> str:
    return " ".join(f"{x:.1f}" for x in os.getloadavg())


def tasks(kinds, sets, folder: Path) -> list[tuple[str, dict]]:
    """(kind, task) of each kind, set and load state, as pipeline.job builds them (the default run's
    vehicle, step, shorten and seed)."""
    from lumped.vehicle.suspension_set import AxleSetting, SuspensionSet

    out = []
    for kind in kinds:
        manoeuvre, load_states, _ = KINDS[kind]
        for name in sets:
            spec = SuspensionSet(name, AxleSetting(*FIXED_SETS[name][0]), AxleSetting(*FIXED_SETS[name][1]))
            for ls in load_states:
                task = {"manoeuvre": manoeuvre, "set": spec.to_dict(), "vehicle": "", "dt": 1e-3, "shorten": 1.0,
                        "seed": None if kind == "ride" else 1, "load_state": ls,
                        "mcap": str(folder / f"{kind}_{len(out)}.mcap")}
                if kind == "ride":
                    task["ride"] = True
                out.append((kind, task))
    return out


def contents(task: dict, result: dict) -> dict:
    """Everything a task produced, for the bit-identity check: the returned summary and ride essentials, and
    the MCAP read back (every array, the summary, the events)."""
    from pipeline.mcap_io import read_recording

    rec = read_recording(task["mcap"])
    out = {"result_summary": result["summary"], "simulated_s": result["simulated_s"], "t": rec.t,
           "body_pose": rec.body_pose, "wheel_poses": rec.wheel_poses, "summary": rec.summary,
           "events": rec.events, **{f"signal {k}": v for k, v in rec.signals.items()}}
    if "ride" in result:
        r = result["ride"]
        out.update({"ride t": r.t, "ride pose": r.body_pose, "ride summary": r.summary,
                    **{f"ride {k}": v for k, v in r.signals.items()}})
    return out


def differences(a, b, where: str = "") -> list[str]:
    """Where ``a`` and ``b`` differ (arrays bit for bit, NaN equal to NaN; floats exactly)."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = [f"{where}/{k}: only on one side" for k in set(a) ^ set(b)]
        for k in a:
            if k in b:
                out += differences(a[k], b[k], f"{where}/{k}")
        return out
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        if len(a) != len(b):
            return [f"{where}: length {len(a)} against {len(b)}"]
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in differences(x, y, f"{where}[{i}]")]
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        if a.shape != b.shape or a.dtype != b.dtype or a.tobytes() != b.tobytes():
            return [f"{where}: arrays differ"]
        return []
    if isinstance(a, float) and isinstance(b, float) and np.isnan(a) and np.isnan(b):
        return []
    return [] if (type(a) is type(b) and a == b) else [f"{where}: {a!r} against {b!r}"]


def main(argv=None) -> int:
    """Print the figures; ``argv``: the command-line arguments (None: ``sys.argv``)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--kinds", default="dlc,fishhook,combined,ride")
    ap.add_argument("--sets", default="initial")
    ap.add_argument("--check", type=Path, default=None)
    ap.add_argument("--profile", default=None)
    args = ap.parse_args(argv)
    kinds = [k for k in args.kinds.split(",") if k]
    sets = [s.strip() for s in args.sets.split(";") if s.strip()]
    from pipeline.series import run_recorded, warm

    print(f"load average before: {load()}")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        warm()
        todo = tasks(kinds, sets, folder)
        seen = set()
        for kind, task in todo:  # one of each kind (the kernels of every path loaded, caches filled)
            if kind not in seen:
                run_recorded(task)
                seen.add(kind)
        if args.profile:
            kind, task = next(kt for kt in todo if kt[0] == args.profile)
            prof = cProfile.Profile()
            prof.enable()
            run_recorded(task)
            prof.disable()
            pstats.Stats(prof).sort_stats("cumulative").print_stats(45)
            pstats.Stats(prof).sort_stats("tottime").print_stats(35)
            return 0
        cpu: dict[tuple, list] = {}
        produced = {}
        from fullcar_bullet import runner

        for r in range(args.repeats):
            for i, (kind, task) in enumerate(todo):
                # every run computes its racing line (in the job, a worker's first lane change and combined run
                # of the four sets does; the others find it): an upper bound of the job's cost
                getattr(runner, "_RACING_LINES", {}).clear()
                c0 = time.process_time()
                result = run_recorded(task)
                cpu.setdefault((kind, task["load_state"], task["set"]["name"]), []).append(time.process_time() - c0)
                if r == 0 and args.check is not None:
                    produced[i] = contents(task, result)
        print(f"CPU time per task (run_recorded, warm), median of {args.repeats} in turns (load average {load()})")
        per_kind: dict[str, list] = {}
        for (kind, ls, name), c in cpu.items():
            med = statistics.median(c)
            per_kind.setdefault(kind, []).append(med)
            print(f"  {kind:9s} {ls:6s} {name:22s} {med:6.3f} s  (runs {' '.join(f'{x:.3f}' for x in c)})")
        if set(per_kind) == set(KINDS):
            total = sum(statistics.mean(per_kind[k]) * len(KINDS[k][1]) * KINDS[k][2] for k in KINDS)
            print(f"  the default job's 24 tasks (each kind's mean over its load states and sets, x 4 sets): "
                  f"{total:6.2f} CPU-s")
        if args.check is not None:
            if not args.check.exists():
                args.check.write_bytes(pickle.dumps(produced))
                print(f"wrote {args.check} ({len(produced)} tasks)")
            else:
                ref = pickle.loads(args.check.read_bytes())
                diff = differences(ref, produced)
                print(f"against {args.check}: {'bit-identical' if not diff else f'{len(diff)} differences'}")
                for d in diff[:40]:
                    print("   ", d)
                return 1 if diff else 0
    print(f"load average after: {load()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
