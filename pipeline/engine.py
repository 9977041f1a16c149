"""The execution engine of sweeps, test series and the verification runs: Dask distributed.

One engine serves one machine's cores and a cluster alike. By default it starts an in-process
``LocalCluster`` with one single-threaded worker process per core (numba's parallel loops and pybullet are
not thread-friendly, so a worker is a process with one thread); ``scheduler="tcp://HOST:PORT"`` sends the
same tasks to an existing cluster (``dask scheduler`` / ``dask worker``); ``workers=0`` runs them one after
the other in the calling process, without Dask. A task is a module-level function (never one defined in
``__main__``: workers import it by name) called with one payload; its results come back keyed by the
task's index and are handed over in index order, so the same inputs give the same bits whatever the
worker count and the order in which tasks finish. A task that raises a :class:`~lumped.errors.SuspoptError`
(a diverged run, an unattainable speed) becomes a :class:`TaskFailure` in its place instead of stopping the
job; any other exception is a bug and stops it.

Every task runs with one numba thread. Every worker is set up once (:class:`WorkerSetup`): a numba cache
folder of its own (concurrent ``cache=True`` writes from several processes corrupt a shared cache, numba
#4807), seeded from and merged back into a per-machine cache under a file lock, and from the kernels this
installation's other processes cached beside the sources (the job's main process, the test suite's), so
the kernels are compiled once per machine and code version, and loaded from the cache by every later
worker; then the job's warm-up runs (compiles or loads every kernel the tasks will use) before the first
task. Workers of the local cluster
die with the process that started them (distributed's child processes watch a pipe to their parent), and
a close while they still start (a Ctrl-C during the job's first seconds) kills them instead of waiting
for their warm-up.
"""

from __future__ import annotations

import logging
import os
import shutil
import signal
import threading
import time
from collections.abc import Callable, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from distributed.diagnostics.plugin import WorkerPlugin
from pydantic import Field

from lumped.errors import SuspoptError
from lumped.schema import StrictModel, integer, number, unset

PRE_SPAWN_ENV = {"OMP_NUM_THREADS": 1, "MKL_NUM_THREADS": 1, "OPENBLAS_NUM_THREADS": 1}
CONNECT_TIMEOUT = 5.0  # s: an unreachable scheduler is an error after this
STOP_WAIT = 3.0  # s: the longest Engine.close waits for a start under way once its workers are killed
# the name distributed.nanny gives the worker processes it spawns (multiprocessing's process name)
WORKER_PROCESS_NAME = "Dask Worker process (from Nanny)"
DASK_LOGGERS = ("distributed", "distributed.worker", "distributed.nanny", "distributed.scheduler")
# distributed's periodic callbacks, for the dashboard and for clusters of many workers, woke each worker's
# event loop about 300 times a second (its statistical profiler every 10 ms, the loop-health tick every 20
# ms, the memory monitor every 100 ms, psutil's system monitor every 500 ms) and the main process's loop
# (the scheduler and the nannies) as often: 0.035 CPU-s a second in each worker and 0.05 in the main
# process, idle or not, about 6 CPU-s of a one-minute job (benchmarks/pipeline_time.py --worker-start
# --idle). No task uses them: the profiler is off, the others run every second or two (the memory
# monitor still stops a runaway worker)
QUIET_TIMERS = {"distributed.worker.profile.enabled": False, "distributed.admin.tick.interval": "1s",
                "distributed.admin.system-monitor.interval": "2s",
                "distributed.worker.memory.monitor-interval": "1s"}
WORKER_ENV = {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
              "MKL_NUM_THREADS": "1", "PYTHONWARNINGS": "ignore::DeprecationWarning"}


class EngineTable(StrictModel):
    """Where the tasks of a sweep or series run (the command line's --scheduler / --workers override it)."""

    scheduler: str = Field("", description="address of a Dask scheduler, tcp://HOST:PORT; '' = a local cluster")
    workers: integer(0, 4096) = unset("worker processes of the local cluster; default: one per core; 0: no "
                                      "cluster, in the calling process")
    batch_size: integer(0, 10**7) = Field(0, description="designs per task (sweeps); 0 = about task_seconds "
                                                         "of work")
    task_seconds: number(0.01, 3600.0) = Field(1.0, description="work per task aimed at [s] (sweeps)")


class EngineError(SuspoptError):
    """The engine cannot run the job (scheduler unreachable, workers missing or unable to import suspopt)."""


class _Closed(EngineError):
    """The engine was closed while it was starting (in the background)."""

    def __init__(self):
        super().__init__("the engine was closed while it was starting")


@dataclass(frozen=True)
class TaskFailure:
    """A task that ended with a user-facing error (``error``: the exception type name) instead of a result,
    or whose worker died (``error`` "KilledWorker")."""

    index: int
    error: str
    message: str

    def __str__(self) -> str:
        return f"{self.error}: {self.message}"


@dataclass(frozen=True)
class TaskTiming:
    """Where and when one task ran: the worker process id and host, and its start and end in the worker
    (wall clock, time.time() [s]), when the engine received its result [s], and the CPU time its worker
    process spent on it [s] (below the wall time when other processes share the cores)."""

    index: int
    host: str
    pid: int
    start: float
    end: float
    received: float
    cpu: float = 0.0

    @property
    def duration(self) -> float:
        return self.end - self.start


def cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


# ------------------------------------------------------------------------------------------------------
# what runs in a worker

def _cache_root() -> Path:
    """The per-machine seed of the workers' numba caches (XDG cache folder, or SUSPOPT_CACHE_DIR)."""
    from lumped.provenance import cache_folder

    return cache_folder("numba")


def _copy_tree(src: Path, dst: Path) -> None:
    """Copy the cache files of ``src`` into ``dst`` (same relative paths), each file through a temporary
    name and a rename, skipping files whose contents are already the same."""
    import filecmp

    for f in src.rglob("*"):
        if not f.is_file() or f.name.endswith(".tmp") or f.name == ".lock":
            continue
        target = dst / f.relative_to(src)
        if target.is_file() and filecmp.cmp(f, target, shallow=False):
            continue
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = target.with_name(f"{target.name}.{os.getpid()}.tmp")
        shutil.copy2(f, tmp)
        os.replace(tmp, target)


# the packages whose numba kernels the tasks run: their caches beside the sources seed a worker's cache
KERNEL_PACKAGES = ("lumped", "fullcar_bullet")


def _package_roots() -> list[Path]:
    """The source folders of :data:`KERNEL_PACKAGES` in this installation."""
    import importlib.util

    roots = []
    for package in KERNEL_PACKAGES:
        spec = importlib.util.find_spec(package)
        roots += [Path(r) for r in (spec.submodule_search_locations or [])] if spec else []
    return roots


def _kernel_subpaths() -> list[str]:
    """The folders, in ``NUMBA_CACHE_DIR``'s layout, that hold the caches of this installation's kernels
    (one per source folder of :data:`KERNEL_PACKAGES`). The machine's seed also holds those of every other
    installation and version that ran on it (121 MB in 2,549 files on the project's shared machine, which
    every worker copied and compared: 5 s of wall time and 1 CPU-s under the seed's lock); a worker needs
    only these."""
    from numba.core.caching import _CacheLocator

    subs = []
    for root in _package_roots():
        for folder in [root, *sorted(p for p in root.rglob("*") if p.is_dir())]:
            if "__pycache__" not in folder.parts and any(folder.glob("*.py")):
                # numba names a source folder's cache folder after the folder alone
                subs.append(_CacheLocator.get_suitable_cache_subpath(str(folder / "x.py")))
    return subs


def _fresh_index(index: Path, source: Path) -> bool:
    """Whether numba's cache index ``index`` was written by this numba for ``source`` as it is now (numba's
    own test when it loads: the numba version and a stamp of the source file) and names at least one
    compiled signature; False when that cannot be told (numba's cache internals changed)."""
    from types import SimpleNamespace

    from numba.core import caching

    try:
        stamp = caching._SourceFileBackedLocatorMixin.get_source_stamp(SimpleNamespace(_py_file=str(source)))
        cache = caching.IndexDataCacheFile(str(index.parent), index.name.removesuffix(".nbi"), stamp)
        return bool(cache._load_index())
    except Exception:
        return False


def _copy_source_caches(dst: Path) -> None:
    """Copy into ``dst``, a folder in ``NUMBA_CACHE_DIR``'s layout, the kernels that a process of this
    installation without ``NUMBA_CACHE_DIR`` cached beside their sources (each package folder's
    ``__pycache__``: a job's main process, the test suite's processes), for every function whose cache in
    ``dst`` is missing or stale and whose cache beside the source is fresh. A function's index and data
    files go together (an index names its own data files), the index last, each through a temporary name
    and a rename.

    ``dst``: the worker's numba cache folder.
    """
    from numba.core.caching import _CacheLocator

    for root in _package_roots():
        for index in root.rglob("__pycache__/*.nbi"):
            # the module's source: numba names a cache "<module>.<function>-<line>.pyXY.nbi"
            source = index.parent.parent / f"{index.name.split('.')[0]}.py"
            # where numba looks for that module's caches under NUMBA_CACHE_DIR
            target = dst / _CacheLocator.get_suitable_cache_subpath(str(source))
            if _fresh_index(target / index.name, source) or not _fresh_index(index, source):
                continue
            stem = index.name.removesuffix(".nbi")
            try:
                target.mkdir(parents=True, exist_ok=True)
                for f in [*index.parent.glob(f"{stem}.*.nbc"), index]:
                    tmp = target / f"{f.name}.{os.getpid()}.tmp"
                    shutil.copy2(f, tmp)
                    os.replace(tmp, target / f.name)
            except OSError:  # a file replaced while it was read: the worker compiles that function
                continue


_WORKER_CACHE: list[Path | None] = [None]  # this worker's own numba cache folder (set by WorkerSetup)
_SEEN_CALLER_FILES: dict[str, tuple[int, int]] = {}  # a caller's cache file -> (size, mtime) when copied


def load_callers_kernels(cache_dir: str) -> None:
    """In a worker: copy into its own numba cache the kernels that the process submitting its tasks has
    cached since the worker started (the lumped kernels a cold job compiles while its workers already run),
    so that a task using them loads them instead of compiling them again:
    the kernels cached beside their sources (:func:`_copy_source_caches`) and, when the caller has its own
    ``NUMBA_CACHE_DIR``, the files there that are new or changed since the last call. Does nothing outside a
    worker with a cache of its own (the calling process itself, the serial engine).

    ``cache_dir``: the caller's ``NUMBA_CACHE_DIR`` ("" when it caches beside the sources).
    """
    local = _WORKER_CACHE[0]
    if local is None or (cache_dir and Path(cache_dir).resolve() == local.resolve()):
        return
    if cache_dir and Path(cache_dir).is_dir():
        src = Path(cache_dir)
        for f in src.rglob("*"):
            if not f.is_file() or f.name.endswith(".tmp") or f.name == ".lock":
                continue
            try:
                st = f.stat()
                if _SEEN_CALLER_FILES.get(str(f)) == (st.st_size, st.st_mtime_ns):
                    continue
                target = local / f.relative_to(src)
                target.parent.mkdir(parents=True, exist_ok=True)
                tmp = target.with_name(f"{target.name}.{os.getpid()}.tmp")
                shutil.copy2(f, tmp)
                os.replace(tmp, target)
                _SEEN_CALLER_FILES[str(f)] = (st.st_size, st.st_mtime_ns)
            except OSError:  # a file replaced while it was read: copied at the next call, or compiled
                continue
    _copy_source_caches(local)


@contextmanager
def one_thread():
    """numba's parallel loops on one thread in the calling thread while the block runs (a task gets one
    core; the caller's own setting comes back afterwards)."""
    import numba

    before = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        yield
    finally:
        numba.set_num_threads(before)


class WorkerSetup(WorkerPlugin):
    """The worker plugin: runs once in every worker before its
    first task. ``warm`` is the job's warm-up function ("module:function"), called with no argument."""

    name = "suspopt-worker-setup"

    def __init__(self, warm: str | None):
        self.warm = warm

    def setup(self, worker=None):
        """Point numba at a per-worker kernel cache and, with a warm-up function, run it once with that cache
        seeded from (and given back to) this machine's shared cache and seeded from the kernels cached beside
        the sources (:func:`_copy_source_caches`).

        ``worker``: the Dask worker (None when called outside a worker: the cache goes under the current
        directory).
        """
        import fcntl
        import sys

        local = Path(getattr(worker, "local_directory", None) or os.getcwd()) / "numba-cache"
        local.mkdir(parents=True, exist_ok=True)
        if "lumped.models.kernels" not in sys.modules:  # dispatchers read the cache folder when created
            os.environ["NUMBA_CACHE_DIR"] = str(local)
            if "numba" in sys.modules:
                from numba.core import config

                config.CACHE_DIR = str(local)
            _WORKER_CACHE[0] = local
        if not self.warm:
            return
        seed = _cache_root()
        seed.mkdir(parents=True, exist_ok=True)
        stamp = seed / f".warm-{_warm_stamp(self.warm)}"
        with open(seed / ".lock", "w") as lock:
            # one worker of this machine at a time: copy the seed, compile what is missing (into this
            # worker's own folder only), give the new files back to the seed; when an earlier warm-up of
            # this code found every kernel in the seed (its stamp), the warm-up only loads them, beside
            # the other workers' (3 s of each worker's start on the project's machine)
            fcntl.flock(lock, fcntl.LOCK_EX)
            try:
                for sub in _kernel_subpaths():
                    if (seed / sub).is_dir():
                        _copy_tree(seed / sub, local / sub)
                _copy_source_caches(local)
                loads_only = stamp.is_file()
                if loads_only:
                    fcntl.flock(lock, fcntl.LOCK_UN)
                before = _listing(local)
                _resolve(self.warm)()
                compiled = _listing(local) != before
                if compiled or not loads_only:
                    if loads_only:  # the seed lacked a kernel after all: give it back
                        fcntl.flock(lock, fcntl.LOCK_EX)
                    _copy_tree(local, seed)
                    if not compiled:
                        _write_stamp(stamp, self.warm)
            finally:
                fcntl.flock(lock, fcntl.LOCK_UN)


def _listing(folder: Path) -> dict[str, tuple[int, int]]:
    """The files under ``folder`` with their size and modification time [ns]: what a warm-up wrote."""
    return {str(f): (st.st_size, st.st_mtime_ns) for f in folder.rglob("*") if f.is_file() and (st := f.stat())}


def _stamp_owner(warm: str) -> str:
    """What a seed's stamp holds: the warm-up function and this installation's kernel source folders, one a
    line, so that a later code version of the same installation knows the stamp for its own."""
    return "\n".join([warm, *(str(r.resolve()) for r in _package_roots())])


def _write_stamp(stamp: Path, warm: str) -> None:
    """Stamp the seed (``stamp``, named by :func:`_warm_stamp`) for the warm-up ``warm`` ("module:function")
    of this code version, and remove the stamps it makes stale: those of this installation's other code
    versions, of installations no longer on disk, and stamps that name no installation (written by older
    code), which would otherwise pile up, one per code version; the stamps of the other installations
    sharing the seed (other clones) stay. A seed that cannot be written is left as it is (the workers then
    warm up one by one under its lock).

    ``stamp``: the stamp file in the seed; ``warm``: the warm-up function.
    """
    owner = _stamp_owner(warm)
    try:
        tmp = stamp.with_name(f"{stamp.name}.{os.getpid()}.tmp")
        tmp.write_text(owner)
        os.replace(tmp, stamp)
    except OSError:
        return
    for old in stamp.parent.glob(".warm-*"):
        if old == stamp or old.name.endswith(".tmp"):
            continue
        try:
            text = old.read_text()
        except OSError:
            continue
        lines = text.splitlines()
        if text == owner or len(lines) < 2 or not all(Path(r).is_dir() for r in lines[1:]):
            old.unlink(missing_ok=True)


def _warm_stamp(warm: str) -> str:
    """A digest of what decides which kernels the warm-up ``warm`` ("module:function") compiles: numba's
    version and the path, size and modification time of every source file of :data:`KERNEL_PACKAGES`
    (numba's own test of a cache entry's freshness)."""
    import hashlib

    import numba

    h = hashlib.sha256(f"{numba.__version__} {warm}".encode())
    for root in _package_roots():
        for f in sorted(root.rglob("*.py")):
            st = f.stat()
            h.update(f"{f.resolve()} {st.st_size} {st.st_mtime_ns}\n".encode())
    return h.hexdigest()[:32]


def _resolve(path: str) -> Callable:
    import importlib

    module, _, name = path.partition(":")
    return getattr(importlib.import_module(module), name)


def _run_task(fn: Callable, payload, index: int, shared=None) -> dict:
    """One task, in a worker or in the calling process: the result or the failure, and its timing."""
    import socket

    start = time.time()
    cpu = time.process_time()
    try:
        with one_thread():
            out = {"ok": True, "result": fn(payload) if shared is None else fn(payload, shared)}
    except SuspoptError as e:
        out = {"ok": False, "error": type(e).__name__, "message": str(e)}
    out.update(index=index, host=socket.gethostname(), pid=os.getpid(), start=start, end=time.time(),
               cpu=time.process_time() - cpu)
    return out


# ------------------------------------------------------------------------------------------------------
# the engine

def _renice(pids: list[int], nice: int) -> None:
    """Give every thread of the processes ``pids`` the niceness ``nice`` (Linux sets it per thread; threads
    started later inherit their starter's). Where that cannot be done (not Linux, not allowed) the workers
    keep the caller's priority."""
    for pid in pids:
        try:
            tids = [int(t) for t in os.listdir(f"/proc/{pid}/task")]
        except OSError:
            tids = [pid]
        for tid in tids:
            try:
                os.setpriority(os.PRIO_PROCESS, tid, nice)
            except (OSError, AttributeError):
                pass


class Engine:
    """``with Engine(scheduler=None, workers=None) as engine: results = engine.map(fn, payloads)``.

    scheduler: address of an existing Dask scheduler ("tcp://HOST:PORT"), or None for an in-process local
        cluster.
    workers: worker processes of the local cluster (None: one per core; 0: no cluster, the tasks run in the
        calling process one after the other). Ignored with ``scheduler``.
    warm: the job's warm-up function ("module:function") run once in every worker before its first task.
    connect_timeout: how long to try to reach the scheduler [s].
    nice: the OS scheduling niceness the local cluster's workers take after their warm-up (0: as the
        calling process; 10: they get the cores the calling process leaves, for a caller whose own work is
        the job's critical path, as ``suspopt run``'s cases are).
    """

    def __init__(self, scheduler: str | None = None, workers: int | None = None, warm: str | None = None,
                 connect_timeout: float = CONNECT_TIMEOUT, nice: int = 0):
        if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 0):
            raise ValueError(f"workers must be a whole number >= 0 (0: in this process), got {workers!r}")
        self.scheduler = scheduler or None
        self.workers = cores() if workers is None else workers
        self.warm = warm
        self.connect_timeout = float(connect_timeout)
        self.nice = int(nice)
        self.client = None
        self.cluster = None
        self.timings: list[TaskTiming] = []
        # a start in a background thread (start_in_background): the thread, its error, the batches
        # submitted meanwhile (None when no start is under way)
        self._starter: threading.Thread | None = None
        self._start_error: BaseException | None = None
        self._pending: list[Batch] | None = None
        self._closing = threading.Event()  # set by close() for the start under way (its own event)
        self._others: set[int] = set()  # other engines' worker processes in this process (_stop_workers)
        self._lock = threading.Lock()

    @property
    def serial(self) -> bool:
        return self.scheduler is None and self.workers == 0

    def describe(self) -> str:
        if self.scheduler:
            return f"Dask cluster at {self.scheduler} ({self.n_workers} workers)"
        if self.serial:
            return "this process (no workers)"
        return f"local Dask cluster of {self.workers} single-threaded worker processes"

    @property
    def started(self) -> bool:
        """Whether the engine runs tasks on workers now or is starting to (:meth:`start_in_background`)."""
        return not self.serial and (self.client is not None or self._starter is not None)

    @property
    def n_workers(self) -> int:
        """Workers the tasks run on (1 for the calling process)."""
        if self.client is None:
            return 1 if self.serial else self.workers
        return max(1, len(self.client.scheduler_info(n_workers=-1)["workers"]))

    def worker_pids(self) -> list[int]:
        """Process ids of the local cluster's workers (empty for a remote cluster or no cluster)."""
        if self.client is None or self.scheduler:
            return []
        return sorted(self.client.run(os.getpid).values())

    def __enter__(self) -> Engine:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def start(self) -> None:
        """Start the local cluster (or connect to the scheduler) and set up every worker (its cache, the
        warm-up); returns when the workers are ready."""
        self._start(threading.Event())

    def _start(self, closing: threading.Event) -> None:
        """:meth:`start`, stopping with :class:`_Closed` after a step once ``closing`` is set (by
        :meth:`close`, for a start in the background)."""
        if self.serial or self.client is not None:
            if self.serial and self.warm:
                _resolve(self.warm)()
            return
        import dask
        from distributed import Client, LocalCluster

        # the workers' own logs go nowhere unless something is wrong
        for name in DASK_LOGGERS:
            logging.getLogger(name).setLevel(logging.ERROR)
        # distributed sets MALLOC_TRIM_THRESHOLD_=65536 in its workers by default; with the many 160 kB
        # signal arrays of a lumped run that made every task about 20 % slower (measured), so the
        # workers keep glibc's own adaptive threshold
        with dask.config.set({"distributed.scheduler.work-stealing": True, "distributed.admin.tick.limit": "60s",
                              "distributed.worker.daemon": True,
                              "distributed.nanny.pre-spawn-environ": PRE_SPAWN_ENV, **QUIET_TIMERS}):
            if self.scheduler:
                try:
                    self.client = Client(self.scheduler, timeout=self.connect_timeout, set_as_default=False)
                except (OSError, TimeoutError) as e:
                    raise EngineError(
                        f"cannot reach the Dask scheduler at {self.scheduler} within {self.connect_timeout:g} s "
                        f"({type(e).__name__}: {e}); start one with 'dask scheduler' and 'dask worker "
                        f"{self.scheduler} --nthreads 1', or leave --scheduler out to use this machine's cores"
                    ) from None
            else:
                self._adopt(closing, cluster=LocalCluster(
                    n_workers=self.workers, threads_per_worker=1, processes=True, dashboard_address=None,
                    silence_logs=logging.ERROR, env=WORKER_ENV))
                self._adopt(closing, client=Client(self.cluster, set_as_default=False))
        if self.scheduler and not self.client.scheduler_info(n_workers=-1)["workers"]:
            try:
                self.client.wait_for_workers(1, timeout=self.connect_timeout)
            except (OSError, TimeoutError):
                self.close()
                raise EngineError(f"the Dask scheduler at {self.scheduler} has no workers; start some with "
                                  f"'dask worker {self.scheduler} --nthreads 1'") from None
        try:
            self.client.register_plugin(WorkerSetup(self.warm), name=WorkerSetup.name)
        except Exception as e:
            if closing.is_set():  # the workers were stopped under it (close)
                raise _Closed() from None
            where = self.describe()
            self.close()
            raise EngineError(f"the workers of {where} could not be set up ({type(e).__name__}: {e}); "
                              "every worker needs the same suspopt installed") from None
        if closing.is_set():
            raise _Closed()
        if self.nice and self.cluster is not None:
            _renice(self.worker_pids(), self.nice)

    def _adopt(self, closing: threading.Event, cluster=None, client=None) -> None:
        """Keep the ``cluster`` or ``client`` just made by the start, for :meth:`close` to stop; if ``closing``
        is set already, stop it here instead and raise :class:`_Closed`."""
        with self._lock:
            if not closing.is_set():
                if cluster is not None:
                    self.cluster = cluster
                if client is not None:
                    self.client = client
                return
        for made in (client, cluster):
            if made is not None:
                made.close()
        raise _Closed()

    def close(self) -> None:
        """Stop the engine: the client, and the local cluster with its workers. A start still under way in
        the background (:meth:`start_in_background`) is cut short instead of awaited: its workers' warm-up
        takes seconds (longer on a loaded machine, and the nannies would wait for it before stopping a
        worker), so their processes are killed (:meth:`_stop_workers`) and the engine is closed within
        about :data:`STOP_WAIT`."""
        starter = self._starter
        if starter is not None and starter is not threading.current_thread():
            self._closing.set()
            deadline = time.monotonic() + STOP_WAIT
            while starter.is_alive() and time.monotonic() < deadline:
                self._stop_workers()
                starter.join(0.05)
            self._starter = None
        with self._lock:
            client, cluster, self.client, self.cluster = self.client, self.cluster, None, None
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()

    def _stop_workers(self) -> None:
        """Kill the worker processes of this engine's local cluster (SIGKILL), having first told their
        nannies not to start them again: those the cluster lists, and while it is being made those the
        nannies of this process spawned since the start began (multiprocessing's children of the name
        distributed gives them). A worker's own task and warm-up are lost; a start is what is being
        stopped."""
        import multiprocessing

        # the scheduler's messages to the killed workers fail, and their futures are reported when collected:
        # noise after a Ctrl-C, not news
        for name in (*DASK_LOGGERS, "asyncio"):
            logging.getLogger(name).setLevel(logging.CRITICAL)
        cluster = self.cluster
        nannies = list(getattr(cluster, "workers", {}).values()) if cluster is not None else []
        pids = set()
        for nanny in nannies:
            if hasattr(nanny, "close_gracefully"):
                nanny.close_gracefully(reason="suspopt-engine-close")
            proc = getattr(nanny, "process", None)
            pids.add(getattr(proc, "pid", None))
        for child in multiprocessing.active_children():
            if child.name == WORKER_PROCESS_NAME and child.pid not in self._others:
                pids.add(child.pid)
        for pid in pids - {None}:
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:  # gone already
                pass

    def start_in_background(self) -> None:
        """Start the engine (the local cluster and its workers' warm-up) in a background thread, so the caller
        can go on with other work meanwhile; :meth:`submit` may be called at once (its tasks are sent when
        the workers are ready) and :meth:`wait_started` re-raises an error of the start."""
        if self.serial or self.client is not None or self._starter is not None:
            return
        import multiprocessing

        self._start_error = None
        self._pending = []
        self._closing = closing = threading.Event()
        # the worker processes of other engines of this process, which _stop_workers leaves alone
        self._others = {c.pid for c in multiprocessing.active_children() if c.name == WORKER_PROCESS_NAME}

        def start():
            try:
                self._start(closing)
            except BaseException as e:  # re-raised in the caller's thread by wait_started
                self._start_error = e
            with self._lock:
                pending, self._pending = self._pending, None
            if self._start_error is None:
                for batch in pending:
                    batch._send()

        self._starter = threading.Thread(target=start, name="suspopt-engine-start", daemon=True)
        self._starter.start()

    def wait_started(self) -> None:
        """Wait for a start begun by :meth:`start_in_background` (at once if there is none); raises its error."""
        if self._starter is not None:
            self._starter.join()
            self._starter = None
        if self._start_error is not None:
            raise self._start_error

    def submit(self, fn: Callable, payloads: Sequence, shared=None, priority: int = 0) -> Batch:
        """Send ``fn(payload)`` for every one of ``payloads`` to the workers without waiting for them; the
        returned :class:`Batch` gathers the results (:meth:`Batch.gather`, or :meth:`Batch.poll` for those
        done so far). In the calling process (no cluster) the tasks run when gathered.

        ``fn``: a module-level function; ``payloads``: one payload per task; ``shared``: data every task
        needs (``fn(payload, shared)`` is called instead), sent to each worker once; ``priority``: Dask's
        task priority (higher first among the tasks waiting for a worker; 0 by default, so a lower one
        takes a worker only when no other task waits).
        """
        if getattr(fn, "__module__", "__main__") == "__main__":
            raise EngineError(f"task function {getattr(fn, '__name__', fn)!r} is defined in __main__; workers can "
                              "only run functions of importable modules")
        batch = Batch(self, fn, list(payloads), shared, priority)
        if self.serial or not batch.payloads:
            return batch
        with self._lock:
            if self._pending is not None:  # still starting: sent by the starting thread
                self._pending.append(batch)
                return batch
        self.wait_started()
        if self.client is None:
            self.start()
        batch._send()
        if batch._error is not None:
            raise batch._error
        return batch

    def map(self, fn: Callable, payloads: Sequence, on_result: Callable | None = None,
            progress: Callable | None = None, units: Sequence[float] | None = None, shared=None) -> list:
        """Run ``fn(payload)`` for every one of ``payloads`` and return the results in payload order (a
        :class:`TaskFailure` where a task raised a SuspoptError): :meth:`submit`, then :meth:`Batch.gather`.

        shared: data every task needs (``fn(payload, shared)`` is called instead): sent to each worker
            once, not with every task.
        on_result(index, result): called in the calling process as each task finishes (in completion
            order), e.g. to write its output at once.
        progress(done, total, eta_s): called after each task with the units done and in all, and the
            estimated time to go [s] (None until something is done).
        units: the amount of work of each task [-] (relative; default 1 each), for the progress and its ETA.
        """
        return self.submit(fn, payloads, shared).gather(on_result, progress, units)

    def overhead(self) -> dict:
        """Scheduling overhead of the tasks run so far, per worker process: the gaps between one task's end
        and the next task's start on the same worker, against the task times [s]; and the CPU time the
        workers spent on the tasks [s], in all and as a share of the tasks' wall time (1 on idle cores)."""
        by_worker: dict[tuple, list[TaskTiming]] = {}
        for t in self.timings:
            by_worker.setdefault((t.host, t.pid), []).append(t)
        gaps, durations = [], [t.duration for t in self.timings]
        for ts in by_worker.values():
            ts.sort(key=lambda t: t.start)
            gaps += [max(0.0, b.start - a.end) for a, b in zip(ts, ts[1:])]
        mean_task = sum(durations) / len(durations) if durations else 0.0
        mean_gap = sum(gaps) / len(gaps) if gaps else 0.0
        busy, cpu = sum(durations), sum(t.cpu for t in self.timings)
        return {"tasks": len(durations), "workers_used": len(by_worker), "mean_task_s": mean_task,
                "mean_gap_s": mean_gap, "gap_fraction": mean_gap / mean_task if mean_task > 0 else 0.0,
                "cpu_s": cpu, "cpu_fraction": cpu / busy if busy > 0 else 0.0}


class Batch:
    """Tasks submitted to an :class:`Engine` (:meth:`Engine.submit`) whose results are not gathered yet.

    ``engine``: the engine they run on; ``fn``: the task function; ``payloads``: one payload per task;
    ``shared``: data every task gets beside its payload (or None); ``priority``: Dask's priority of its
    tasks (higher first).
    """

    def __init__(self, engine: Engine, fn: Callable, payloads: list, shared, priority: int = 0):
        self.engine = engine
        self.fn = fn
        self.payloads = payloads
        self.shared = shared
        self.priority = int(priority)
        self.futures = None
        self.results: list = [None] * len(payloads)
        self.taken: set[int] = set()  # the tasks whose results were handed over (gather, poll)
        self.timings: dict[int, TaskTiming] = {}  # where and when each of them ran
        self._sent = threading.Event()  # set when the tasks are on the cluster (or sending them failed)
        self._error: BaseException | None = None
        self._callbacks: list[Callable] = []  # called as each task finishes (add_done_callback)

    def _send(self) -> None:
        if self.done:  # cancelled before it could be sent (the engine was still starting)
            self._sent.set()
            return
        try:
            client = self.engine.client
            shared = self.shared
            tag = f"{os.getpid()}-{id(self)}-{time.time_ns()}"
            if shared is not None:
                # a copy on every worker: with one copy on one worker the scheduler placed the first tasks there
                # (data locality) and the others idled until they stole one (about 1 s at a sweep's start on
                # two workers, measured); a dict alone would be scattered per key
                [shared] = client.scatter([shared], hash=False, broadcast=True)
            # keys carry the index, so a result is placed by its key whatever order the tasks finish in
            futures = [client.submit(_run_task, self.fn, p, i, shared, key=f"suspopt-task-{i}-{tag}",
                                     pure=False, priority=self.priority) for i, p in enumerate(self.payloads)]
            with self.engine._lock:
                self.futures = futures
                callbacks = list(self._callbacks)
            for fn in callbacks:
                self._attach(fn)
        except BaseException as e:  # re-raised by gather, in the caller's thread
            self._error = e
        finally:
            self._sent.set()

    def add_done_callback(self, fn: Callable) -> None:
        """Call ``fn()`` (no argument) each time one of the batch's tasks finishes (done, failed or
        cancelled), in a thread of the Dask client, not the caller's; for tasks not sent yet (the engine
        still starting) from when they are sent. Nothing is called for a batch run in the calling process.

        ``fn``: the function to call; it must be quick and must not raise.
        """
        if self.engine.serial:
            return
        with self.engine._lock:
            self._callbacks.append(fn)
            sent = self.futures is not None
        if sent:
            self._attach(fn)

    def _attach(self, fn: Callable) -> None:
        for f in self.futures:
            f.add_done_callback(lambda _f, fn=fn: fn())

    @property
    def done(self) -> bool:
        """Whether every result has been handed over."""
        return len(self.taken) == len(self.payloads)

    @property
    def finished(self) -> bool:
        """Whether every task has finished (its result may not be handed over yet); False in the calling
        process (its tasks run when gathered) until they are gathered."""
        if self.done or not self.payloads:
            return True
        if self.engine.serial or not self._sent.is_set() or self.futures is None:
            return False
        return all(f.done() for f in self.futures)

    def cancel(self) -> None:
        """Cancel the tasks that have not finished (their results will not be handed over)."""
        for i, f in enumerate(self.futures or []):
            if i not in self.taken and not f.done():
                f.cancel()
        self.taken.update(range(len(self.payloads)))

    def _hand(self, raw: dict, received: float, on_result: Callable | None):
        """Record the raw outcome ``raw`` of a task (received at ``received``, time.time() [s]) and hand its
        result to ``on_result``."""
        i = raw["index"]
        self.engine.timings.append(TaskTiming(i, raw["host"], raw["pid"], raw["start"], raw["end"], received,
                                              raw.get("cpu", 0.0)))
        self.timings[i] = self.engine.timings[-1]
        res = raw["result"] if raw["ok"] else TaskFailure(i, raw["error"], raw["message"])
        self.results[i] = res
        self.taken.add(i)
        if on_result is not None:
            on_result(i, res)
        return res

    def _outcome(self, f, i: int) -> dict:
        """The raw outcome of the finished future ``f`` of task ``i`` (a dead worker's as a failure)."""
        from distributed.client import FutureCancelledError
        from distributed.scheduler import KilledWorker

        try:
            return f.result()
        except KilledWorker as e:  # the worker died (twice) under this task
            return {"ok": False, "error": "KilledWorker", "message": f"the worker running it died ({e})",
                    "index": i, "host": "", "pid": 0, "start": time.time(), "end": time.time()}
        except (FutureCancelledError, OSError) as e:
            raise EngineError(f"lost the connection to {self.engine.describe()} ({type(e).__name__}: {e})") \
                from None

    def poll(self, on_result: Callable | None = None) -> int:
        """Hand over the results of the tasks that have finished since the last call, without waiting for the
        others (none in the calling process: its tasks run when gathered). Returns how many were handed.

        ``on_result(index, result)``: called in the calling process for each of them.
        """
        if self.engine.serial or not self._sent.is_set() or self.futures is None:
            if self._error is not None:
                raise self._error
            return 0
        n = 0
        for i, f in enumerate(self.futures):
            if i not in self.taken and f.done():
                self._hand(self._outcome(f, i), time.time(), on_result)
                f.release()
                n += 1
        return n

    def gather(self, on_result: Callable | None = None, progress: Callable | None = None,
               units: Sequence[float] | None = None) -> list:
        """Wait for every task of the batch and return the results in payload order (a :class:`TaskFailure`
        where a task raised a SuspoptError); the tasks already handed over by :meth:`poll` are not handed
        again.

        on_result(index, result): called in the calling process as each task finishes (in completion
            order), e.g. to write its output at once.
        progress(done, total, eta_s): called after each task with the units done and in all, and the
            estimated time to go [s] (None until something is done).
        units: the amount of work of each task [-] (relative; default 1 each), for the progress and its ETA.
        """
        engine, payloads = self.engine, self.payloads
        units = [1.0] * len(payloads) if units is None else [float(u) for u in units]
        total = sum(units)
        done = sum(units[i] for i in self.taken)
        t0 = time.perf_counter()

        def take(raw: dict, received: float):
            nonlocal done
            self._hand(raw, received, on_result)
            done += units[raw["index"]]
            if progress is not None:
                elapsed = time.perf_counter() - t0
                progress(done, total, elapsed * (total - done) / done if done > 0 else None)

        if not payloads:
            return self.results
        if engine.serial:
            for i, p in enumerate(payloads):
                if i not in self.taken:
                    take(_run_task(self.fn, p, i, self.shared), time.time())
            return self.results
        engine.wait_started()
        self._sent.wait()
        if self._error is not None:
            raise self._error
        from distributed import as_completed

        futures = self.futures
        index = {f.key: i for i, f in enumerate(futures)}
        try:
            for f in as_completed([f for i, f in enumerate(futures) if i not in self.taken], loop=engine.client.loop):
                take(self._outcome(f, index[f.key]), time.time())
                f.release()
        finally:
            for i, f in enumerate(futures):
                if i not in self.taken and not f.done():
                    f.cancel()
        return self.results
