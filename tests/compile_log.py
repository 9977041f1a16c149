"""Which test compiles which numba kernel: a pytest plugin that logs every signature a test process compiles
(not the ones it loads from the cache), with its own wall and CPU time and the test that was running, one
JSON line each, to the file named by ``COMPILE_LOG``; and a summary. For a fresh checkout, where the
compile is what the cached run does not pay::

    COMPILE_LOG=compile.jsonl PYTHONPATH=tests pytest -q -p compile_log
    python tests/compile_log.py compile.jsonl

Only the suite's own processes are seen (xdist workers included); the Dask workers and the subprocesses the
tests start are not. Not loaded by the default run.
"""

from __future__ import annotations

import json
import os
import sys
import threading
import time
from collections import defaultdict

_current = {"test": "(collection)"}


def time_compiles(on_compile) -> None:
    """Time every ``Dispatcher.compile`` of this process that compiles or loads a signature from then on, and
    call ``on_compile(row)`` with a dict for each when it finishes: name (module.qualname), sig, wall and
    cpu [s] (this thread's, nested compiles included), own_wall and own_cpu [s] (nested compiles taken
    out), cached (loaded from numba's cache rather than compiled), depth (0: not nested in another's
    compile), thread. Shared with benchmarks/compile_census.py.

    ``on_compile``: called with each row, in the order the compiles finish.
    """
    from numba.core import dispatcher

    original = dispatcher.Dispatcher.compile
    stack: list[dict] = []

    def compile(self, sig):
        args = tuple(sig) if not hasattr(sig, "args") else tuple(sig.args)
        if self.overloads.get(args) is not None:
            return original(self, sig)
        hits = sum(self._cache_hits.values())
        frame = {"nested_wall": 0.0, "nested_cpu": 0.0}
        stack.append(frame)
        w0, c0 = time.perf_counter(), time.thread_time()
        try:
            return original(self, sig)
        finally:
            wall, cpu = time.perf_counter() - w0, time.thread_time() - c0
            stack.pop()
            if stack:
                stack[-1]["nested_wall"] += wall
                stack[-1]["nested_cpu"] += cpu
            on_compile({"name": f"{getattr(self.py_func, '__module__', '')}.{self.py_func.__qualname__}",
                        "sig": ", ".join(str(a) for a in args), "wall": wall, "cpu": cpu,
                        "own_wall": wall - frame["nested_wall"], "own_cpu": cpu - frame["nested_cpu"],
                        "cached": sum(self._cache_hits.values()) > hits, "depth": len(stack),
                        "thread": threading.current_thread().name})

    dispatcher.Dispatcher.compile = compile


def _install(path: str, worker: str) -> None:
    lock = threading.Lock()

    def log(row):
        if row["cached"]:  # loaded, not compiled
            return
        row.update(test=_current["test"], worker=worker)
        with lock, open(path, "a") as f:
            f.write(json.dumps(row) + "\n")

    time_compiles(log)


def pytest_configure(config):
    path = os.environ.get("COMPILE_LOG")
    if path:
        _install(path, getattr(config, "workerinput", {}).get("workerid", "main"))


def pytest_runtest_protocol(item, nextitem):
    _current["test"] = item.nodeid


def _summary(path: str, top: int = 30) -> None:
    rows = [json.loads(line) for line in open(path)]
    by_test, by_kernel = defaultdict(float), defaultdict(lambda: [0.0, 0])
    for r in rows:
        by_test[(r["worker"], r["test"])] += r["own_cpu"]
        k = by_kernel[r["name"]]
        k[0] += r["own_cpu"]
        k[1] += 1
    print(f"{len(rows)} signatures compiled, {sum(r['own_cpu'] for r in rows):.1f} CPU-s in all")
    print("  CPU-s  times  kernel (every compile of it, in any test process)")
    for name, (cpu, n) in sorted(by_kernel.items(), key=lambda kv: -kv[1][0])[:top]:
        print(f"  {cpu:6.1f}  {n:5d}  {name}")
    print("  CPU-s  worker  test")
    for (worker, test), cpu in sorted(by_test.items(), key=lambda kv: -kv[1])[:top]:
        print(f"  {cpu:6.1f}  {worker:6s}  {test}")


if __name__ == "__main__":
    _summary(sys.argv[1], *(int(a) for a in sys.argv[2:3]))
