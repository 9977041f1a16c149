"""The lumped kernels' warm-up (lumped.models.warm_kernels.warm) and the job's background compile of them
(pipeline.job._KernelWarmup), the Dask workers' cache seeded from the caches beside the sources
(pipeline.engine._copy_source_caches), and the RK4 loops' code not depending on which compiled first."""

import os
import subprocess
import sys

from lumped.models.warm_kernels import compiled
from pipeline.job import _KernelWarmup


def _python(code_or_module: list[str], cache: str | None) -> str:
    """Run Python with numba's cache in ``cache`` (None: beside the sources) and return its output."""
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    if cache is not None:
        env["NUMBA_CACHE_DIR"] = cache
    return subprocess.run([sys.executable, *code_or_module], env=env, capture_output=True, text=True,
                          check=True).stdout


def test_the_warm_up_process_fills_an_empty_cache(tmp_path):
    cache = str(tmp_path / "numba")
    probe = ["-c", "from lumped.models.warm_kernels import compiled; print(compiled('quarter'), compiled('half'))"]
    assert _python(probe, cache).split() == ["False", "False"]
    assert _python(["-m", "lumped.models.warm_kernels", "quarter"], cache).split() == ["quarter"]
    assert _python(probe, cache).split() == ["True", "False"]


def test_no_background_compile_when_cached_or_nothing_to_overlap():
    from lumped.models.warm_kernels import warm

    warm(("quarter",))  # this process's cache now holds the quarter car's kernels
    assert compiled("quarter")
    for models in (["quarter", "quarter"], ["quarter"], []):
        w = _KernelWarmup(models)
        assert w.proc is None and not w.pending("quarter")
        w.wait("quarter")  # returns at once
        w.close()


def test_a_workers_cache_is_seeded_from_the_caches_beside_the_sources(tmp_path):
    # a process without NUMBA_CACHE_DIR (a job's main process, the suite's) caches the kernels beside the
    # sources; a Dask worker's own cache folder (NUMBA_CACHE_DIR) then loads them instead of compiling
    from pipeline.engine import _copy_source_caches

    _python(["-m", "lumped.models.warm_kernels", "quarter"], None)
    worker = tmp_path / "worker"
    probe = ["-c", "from lumped.models.warm_kernels import compiled; print(compiled('quarter'))"]
    assert _python(probe, str(worker)).split() == ["False"]
    _copy_source_caches(worker)
    copied = {f: f.stat().st_ino for f in worker.rglob("*") if f.is_file()}
    assert any(f.suffix == ".nbi" for f in copied) and any(f.suffix == ".nbc" for f in copied)
    assert _python(probe, str(worker)).split() == ["True"]
    _copy_source_caches(worker)  # what the worker's cache holds fresh is kept as it is
    assert {f: f.stat().st_ino for f in worker.rglob("*") if f.is_file()} == copied  # not replaced


def test_the_stops_stay_out_of_line_whichever_loop_compiles_first(tmp_path):
    # numba's forceinline is inherited by a helper compiled inside an LLVM-inlined look-up, and both loops
    # call such look-ups; the stops' helper sets it False, so the loop compiled second does not inline the
    # stops compiled inside the first (inlined, they made the half car's loop 23 % slower when the quarter
    # car's compiled first, the job's warm-up order)
    code = """
import sys
import numpy as np
from lumped.excitation import inputs
from lumped.models import half_car, kernels, quarter_car
from lumped.vehicle.description import load_vehicle
v = load_vehicle()
road = inputs.sine(0.01, 2.0, 0.05, 1e-3)
runs = {"quarter": lambda: quarter_car.simulate(quarter_car.QuarterCarParams.from_vehicle(v, "nonlinear",
                                                                                         "nonlinear"), road),
        "half": lambda: half_car.simulate(half_car.HalfCarParams.from_vehicle(v, "nonlinear", "nonlinear"),
                                          road, road)}
for model in sys.argv[1:]:
    runs[model]()
for loop in (kernels.quarter_car_rk4, kernels.half_car_rk4):
    llvm = loop.inspect_llvm(loop.signatures[0])
    print(sum("call" in ln and "_stop_force" in ln for ln in llvm.splitlines()))
"""
    calls = _python(["-c", code, "quarter", "half"], str(tmp_path / "numba")).split()
    assert len(calls) == 2 and all(int(c) > 0 for c in calls), calls
