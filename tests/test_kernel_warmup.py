"""The lumped kernels' warm-up (lumped.models.warm_kernels.warm) and the job's background compile of them
(pipeline.job._KernelWarmup), the Dask workers' cache seeded from the caches beside the sources
(pipeline.engine._copy_source_caches), and the RK4 loops' code not depending on which compiled first."""

import os
import subprocess
import sys

import pytest

from lumped.models.warm_kernels import compiled
from pipeline.job import _KernelWarmup


def _python(code_or_module: list[str], cache: str | None) -> str:
    """Run Python with numba's cache in ``cache`` (None: beside the sources) and return its output."""
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    if cache is not None:
        env["NUMBA_CACHE_DIR"] = cache
    return subprocess.run([sys.executable, *code_or_module], env=env, capture_output=True, text=True,
                          check=True).stdout


# One process with an empty cache compiles the lumped kernels as a cold job does, for the two tests below (a
# cold compile of the quarter car is about 7 CPU-s: it is paid once): it reads the cache index first, runs the
# job's background compile of the quarter car (the module's ``__main__``, as ``python -m
# lumped.models.warm_kernels quarter`` runs it), reads the index again, then runs the half car, whose loop is
# compiled after the quarter car's, and prints, per RK4 loop, how many of its LLVM lines call the stops
_COLD = """
import runpy
import sys
from lumped.models.warm_kernels import compiled
print(compiled("quarter"), compiled("half"))
del sys.modules["lumped.models.warm_kernels"]  # run_module runs the module afresh, as python -m does
sys.argv = ["warm_kernels", "quarter"]
runpy.run_module("lumped.models.warm_kernels", run_name="__main__")
from lumped.models.warm_kernels import compiled
print(compiled("quarter"), compiled("half"))
from lumped.excitation import inputs
from lumped.models import half_car, kernels
from lumped.vehicle.description import load_vehicle
road = inputs.sine(0.01, 2.0, 0.05, 1e-3)
half_car.simulate(half_car.HalfCarParams.from_vehicle(load_vehicle(), "nonlinear", "nonlinear"), road, road)
for loop in (kernels.quarter_car_rk4, kernels.half_car_rk4):
    llvm = loop.inspect_llvm(loop.signatures[0])
    print(sum("call" in ln and "_stop_force" in ln for ln in llvm.splitlines()))
"""


@pytest.fixture(scope="module")
def cold(tmp_path_factory):
    """The output lines of _COLD, run in a fresh process with an empty numba cache."""
    return _python(["-c", _COLD], str(tmp_path_factory.mktemp("numba"))).splitlines()


def test_the_warm_up_process_fills_an_empty_cache(cold):
    assert cold[0].split() == ["False", "False"]
    assert cold[1].split() == ["quarter"]  # the job's background compile prints each model when it is done
    assert cold[2].split() == ["True", "False"]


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


def test_the_stops_stay_out_of_line_whichever_loop_compiles_first(cold):
    # numba's forceinline is inherited by a helper compiled inside an LLVM-inlined look-up, and both loops
    # call such look-ups; the stops' helper sets it False, so the loop compiled second does not inline the
    # stops compiled inside the first (inlined, they made the half car's loop 23 % slower when the quarter
    # car's compiled first, the job's warm-up order, which _COLD runs)
    calls = cold[3:]
    assert len(calls) == 2 and all(int(c) > 0 for c in calls), calls


def test_a_worker_copies_only_this_installations_kernels_from_the_machines_seed(tmp_path, monkeypatch):
    # the machine's seed holds the kernel caches of every installation that ran on it (other clones, other
    # versions); a worker copies the folders of this installation's kernels and leaves the others
    from types import SimpleNamespace

    from pipeline.engine import WorkerSetup, _kernel_subpaths

    seed = tmp_path / "cache" / "numba"
    mine, other = seed / _kernel_subpaths()[0], seed / "models_0123456789abcdef0123456789abcdef01234567"
    for folder in (mine, other):
        folder.mkdir(parents=True)
        (folder / "k.f-1.py311.nbi").write_bytes(b"index of " + folder.name.encode())
    monkeypatch.setenv("SUSPOPT_CACHE_DIR", str(tmp_path / "cache"))
    WorkerSetup("os:getpid").setup(SimpleNamespace(local_directory=str(tmp_path / "worker")))
    local = tmp_path / "worker" / "numba-cache"
    assert (local / mine.name / "k.f-1.py311.nbi").read_bytes() == b"index of " + mine.name.encode()
    assert not (local / other.name).exists()
    assert (other / "k.f-1.py311.nbi").is_file()  # the seed keeps what it had


_PROBE = {"seed": None, "write": None, "lock_free": []}


def _probe_warm():
    """A warm-up for WorkerSetup: notes whether the seed's lock is free while it runs, and writes the file
    ``_PROBE["write"]`` (a kernel it compiled) if set."""
    import fcntl

    with open(_PROBE["seed"] / ".lock", "w") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            _PROBE["lock_free"].append(False)
        else:
            fcntl.flock(f, fcntl.LOCK_UN)
            _PROBE["lock_free"].append(True)
    if _PROBE["write"] is not None:
        _PROBE["write"].parent.mkdir(parents=True, exist_ok=True)
        _PROBE["write"].write_bytes(b"compiled")


def test_workers_warm_up_beside_each_other_once_the_seed_holds_every_kernel(tmp_path, monkeypatch):
    # the seed's lock keeps a cold start's workers from compiling the same kernels twice; once a warm-up
    # of this code found every kernel in the seed (it compiled nothing), later ones only load, without it
    from types import SimpleNamespace

    from pipeline.engine import WorkerSetup, _kernel_subpaths

    seed = tmp_path / "cache" / "numba"
    monkeypatch.setenv("SUSPOPT_CACHE_DIR", str(tmp_path / "cache"))
    _PROBE.update(seed=seed, lock_free=[])
    setup = WorkerSetup(f"{__name__}:_probe_warm")
    sub = _kernel_subpaths()[0]

    def worker(k, compiles):
        local = tmp_path / f"worker{k}"
        _PROBE["write"] = local / "numba-cache" / sub / f"new{k}.nbc" if compiles else None
        setup.setup(SimpleNamespace(local_directory=str(local)))

    worker(1, compiles=True)  # cold: under the lock, its kernel given to the seed, no stamp
    assert (seed / sub / "new1.nbc").is_file() and not list(seed.glob(".warm-*"))
    worker(2, compiles=False)  # found everything: stamps the seed
    assert len(list(seed.glob(".warm-*"))) == 1
    worker(3, compiles=False)  # loads only: beside the others
    worker(4, compiles=True)  # the seed lacked a kernel after all: given back
    assert _PROBE["lock_free"] == [False, False, True, True]
    assert (seed / sub / "new4.nbc").is_file()
    assert (tmp_path / "worker4" / "numba-cache" / sub / "new1.nbc").is_file()  # seeded from the seed


def test_a_new_stamp_removes_the_stale_ones_and_keeps_other_installations(tmp_path, monkeypatch):
    # one stamp per code version would pile up in the seed: writing this version's removes this
    # installation's older ones, those of installations gone from disk and those naming none (older code),
    # and keeps those of another installation that still exists
    from types import SimpleNamespace

    from pipeline.engine import WorkerSetup, _stamp_owner, _warm_stamp

    seed = tmp_path / "cache" / "numba"
    seed.mkdir(parents=True)
    monkeypatch.setenv("SUSPOPT_CACHE_DIR", str(tmp_path / "cache"))
    warm = f"{__name__}:_probe_warm"
    other_clone = tmp_path / "other" / "lumped"
    other_clone.mkdir(parents=True)
    stamps = {"older version": _stamp_owner(warm), "no owner": "",
              "gone clone": f"{warm}\n{tmp_path / 'gone' / 'lumped'}", "other clone": f"{warm}\n{other_clone}"}
    for k, text in enumerate(stamps.values()):
        (seed / f".warm-{k:032d}").write_text(text)
    _PROBE.update(seed=seed, lock_free=[], write=None)
    WorkerSetup(warm).setup(SimpleNamespace(local_directory=str(tmp_path / "worker")))
    current = seed / f".warm-{_warm_stamp(warm)}"
    assert current.read_text() == _stamp_owner(warm)
    assert sorted(p.name for p in seed.glob(".warm-*")) == sorted([current.name, f".warm-{3:032d}"])
