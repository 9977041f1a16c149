"""Where the test suite's time goes: a pytest plugin that logs each test's wall and CPU time, and a summary.

pytest's ``--durations`` gives wall times only, which on a shared machine say more about the neighbours
than about the tests. The plugin logs, per test (set-up, call and tear-down together, so a module
fixture counts where it is built), the wall time, the CPU time of the test process and that of the child
processes it waited for (Dask workers when their cluster closes, subprocesses), the xdist worker and the
load average, one JSON line per test, to the file named by ``CPU_LOG``::

    CPU_LOG=cpu.jsonl PYTHONPATH=tests /usr/bin/time -v pytest -q -p cpu_log
    python tests/cpu_log.py cpu.jsonl [MODULES [TESTS]]

The second command prints the total, the modules by CPU time and the most expensive tests. Not loaded
by the default run.
"""

from __future__ import annotations

import json
import os
import resource
import sys
import time
from collections import defaultdict

import pytest


def _cpu() -> tuple[float, float]:
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime, kids.ru_utime + kids.ru_stime


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    """Time one test's set-up, call and tear-down and append the record to ``$CPU_LOG``.

    ``item``: the test; ``nextitem``: the test after it (unused; pytest's hook signature).
    """
    path = os.environ.get("CPU_LOG")
    t0, (own0, kids0) = time.perf_counter(), _cpu()
    yield
    if not path:
        return
    own1, kids1 = _cpu()
    record = {"id": item.nodeid, "wall": time.perf_counter() - t0, "cpu_self": own1 - own0,
              "cpu_children": kids1 - kids0, "worker": os.environ.get("PYTEST_XDIST_WORKER", "main"),
              "end": time.time(), "load": os.getloadavg()[0]}
    with open(path, "a") as f:  # one short line per write: the xdist workers append to the same file
        f.write(json.dumps(record) + "\n")


def summary(path: str, modules: int = 25, tests: int = 25) -> str:
    """The log at ``path`` as text: total CPU time, the ``modules`` and ``tests`` costing the most CPU."""
    records = [json.loads(line) for line in open(path)]
    per_module: dict[str, list[float]] = defaultdict(lambda: [0.0, 0.0, 0])
    for r in records:
        m = per_module[r["id"].split("::")[0]]
        m[0] += r["cpu_self"] + r["cpu_children"]
        m[1] += r["wall"]
        m[2] += 1
    total = sum(m[0] for m in per_module.values())
    loads = [r["load"] for r in records]
    lines = [f"{len(records)} tests: {total:.1f} CPU-s in the tests (load average {min(loads):.1f}-{max(loads):.1f})",
             "  CPU-s   wall-s  tests  module"]
    for name, (cpu, wall, n) in sorted(per_module.items(), key=lambda kv: -kv[1][0])[:modules]:
        lines.append(f"{cpu:7.1f}  {wall:7.1f}  {n:5d}  {name}")
    lines.append("  CPU-s (children)  wall-s  test")
    for r in sorted(records, key=lambda r: -(r["cpu_self"] + r["cpu_children"]))[:tests]:
        cpu = r["cpu_self"] + r["cpu_children"]
        lines.append(f"{cpu:7.1f} ({r['cpu_children']:5.1f})  {r['wall']:7.1f}  {r['id']}")
    return "\n".join(lines)


if __name__ == "__main__":
    print(summary(sys.argv[1], *(int(a) for a in sys.argv[2:4])))
