"""Shared fixtures. Tests run against the repository checkout (also when the package is installed)."""

import sys
from pathlib import Path

import pytest

# The suite's processes write Python's bytecode caches even where the environment turns them off
# (PYTHONDONTWRITEBYTECODE=1): otherwise every one of the suite's processes (the two xdist workers,
# each Dask worker, each subprocess) compiles the project's modules and the rewritten test modules from
# source again (measured: 2 CPU-s of an xdist worker's 6 s collection, 0.3 s for a process importing
# the pipeline). The worker processes and subprocesses read the caches these
# write. (__pycache__ is where numba caches the kernels too, and is ignored by git.) Set before the project
# is first imported: the fixtures below import it when they run.
sys.dont_write_bytecode = False


@pytest.fixture(scope="session")
def vehicle():
    from lumped.vehicle.description import load_vehicle

    return load_vehicle()


@pytest.fixture(scope="session")
def paper_optima(vehicle):
    """The paper's six cases at full length with the default global-then-local search (a few seconds)."""
    from lumped.study.cases import paper_cases, run_case

    out = {}
    for name in paper_cases():
        out[name] = run_case(name, vehicle, previous=out.get("hc_nonlinear"))
    return out


# The modules that take most of the suite's time, heaviest first (measured per module with tests/cpu_log.py
# on the 2-core machine, CPU and wall time: the Dask-cluster and end-to-end pipeline modules, the modules
# that compile kernels cold, draw figures or start processes, then the full-car manoeuvre modules).
# pytest-xdist's --dist loadscope gives each worker one module at a time in collection order
# (--no-loadscope-reorder keeps that order instead of sorting modules by their number of tests), so starting
# with these -- the longest jobs first -- leaves the quick modules (under about 3 s each) to fill in at the
# end and both cores finish together instead of one idling while the other runs a long module it picked up
# last (test_schedule.py, 55 s at a load of 8, and test_kernel_warmup.py, when not listed: the other
# worker idled for the last 33 s). The second is not a Dask-cluster module, so the two workers do not start
# their clusters at the same moment (every cluster worker of the machine warms its kernels under one lock,
# pipeline.engine.WorkerSetup).
HEAVY_FIRST = ("test_pipeline.py", "test_roll_comparison.py", "test_sweep.py", "test_inspection.py",
               "test_schedule.py", "test_outputs.py", "test_kernel_warmup.py", "test_own_vehicle.py",
               "test_series.py", "test_determinism.py", "test_cases.py", "test_shape.py",
               "test_fullcar_steady_state.py", "test_characteristics.py", "test_schemas.py", "test_fullcar_step.py",
               "test_fullcar_cross_fidelity.py", "test_loader_properties.py", "test_fullcar_dlc.py",
               "test_fullcar_manoeuvres.py", "test_fullcar_ride.py", "test_replay.py", "test_half_car.py")


# Modules that use the same expensive session fixture, handed to one xdist worker as one unit (the first
# module's place in HEAVY_FIRST, its tests first): a session fixture is built once per worker, so with the
# modules on two workers it was built twice. paper_optima (the paper's six cases at full length) took
# 5-6 CPU-s in each worker (2026-12-18, load average 4-5).
SAME_WORKER = {"test_roll_comparison.py": "paper_optima", "test_cases.py": "paper_optima"}


def _unit(nodeid: str) -> str:
    """The xdist work unit of the test ``nodeid``: its module, or its SAME_WORKER group."""
    module = nodeid.split("::", 1)[0]
    group = SAME_WORKER.get(module.rsplit("/", 1)[-1])
    return f"same worker: {group}" if group else nodeid.rsplit("::", 1)[0]


@pytest.hookimpl(tryfirst=True)
def pytest_xdist_make_scheduler(config, log):
    """With ``--dist loadscope``, xdist's scheduler by module, but with the SAME_WORKER modules as one unit.

    ``config``: the pytest configuration; ``log``: xdist's log producer for the scheduler.
    """
    if config.getvalue("dist") != "loadscope":
        return None
    from xdist.scheduler import LoadScopeScheduling

    class _Scheduling(LoadScopeScheduling):
        def _split_scope(self, nodeid):
            return _unit(nodeid)

    return _Scheduling(config, log)


def pytest_collection_modifyitems(config, items):
    """Run the heaviest modules first (HEAVY_FIRST), each module's tests in their own order, every test kept.

    ``config``: the pytest configuration; ``items``: the collected tests, reordered in place.
    """
    gone = [name for name in [*HEAVY_FIRST, *SAME_WORKER] if not (Path(__file__).parent / name).is_file()]
    if gone:  # a renamed module would silently lose its place at the front
        raise pytest.UsageError(f"tests/conftest.py HEAVY_FIRST or SAME_WORKER names modules that do not exist: "
                                f"{gone}")
    rank = {name: i for i, name in enumerate(HEAVY_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: the rest keep their order


def _warm_lumped():
    from lumped.models.warm_kernels import warm
    from pipeline.sweep import warm as warm_sweep

    warm(("half", "quarter"))
    warm_sweep(("qc_linear_random", "qc_nonlinear_damper"))  # the sweeps' ride-metric kernels, on the quarter car


def _warm_full_car():
    from pipeline.series import warm as warm_full_car

    warm_full_car()


@pytest.fixture(scope="session", autouse=True)
def compiled_kernels(request, tmp_path_factory):
    """With xdist workers, compile the numba kernels at the start in two parts, each worker its own part
    first: in a fresh checkout both workers otherwise compile the same kernels at the same moment. Each part
    is compiled under a lock shared by the session's workers, so a worker that reaches the other's part
    waits for it and then loads it from the checkout's cache instead of compiling it again (with the kernels
    cached it only loads them). Without xdist it does nothing: the tests compile or load the kernels as they
    need them.

    ``request``: the session's request (tells the xdist worker); ``tmp_path_factory``: gives the session's
    shared temporary folder, where the locks are.
    """
    import fcntl

    worker = getattr(request.config, "workerinput", {}).get("workerid")
    if worker is None:
        return
    # two parts of about the same cold compile (2026-12-18, load average 7: the lumped models' kernels and the
    # sweeps' ride metrics 17 CPU-s, the full car's 20; the half car's alone was 27 before it was inlined by
    # LLVM, when it made a part of its own and the other worker waited for it)
    parts = [("lumped", _warm_lumped), ("full-car", _warm_full_car)]
    first = int(worker.removeprefix("gw") or 0) % len(parts)
    shared = tmp_path_factory.getbasetemp().parent
    for name, warm in parts[first:] + parts[:first]:
        with open(shared / f"kernels-{name}.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            try:
                warm()
            finally:
                fcntl.flock(lock, fcntl.LOCK_UN)
