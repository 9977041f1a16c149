"""Ctrl-C during a JIT compile is deferred until the compile returns (pipeline.interrupts), and Ctrl-C (or
any error) while the engine's workers warm up ends the job at once (pipeline.engine.Engine.close)."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import psutil
import pytest

from pipeline.interrupts import handle_sigint, in_gc_callback, in_jit_compiler


def _frame_in(module: str):
    """A frame whose code belongs to the module called ``module``."""
    ns = {"__name__": module, "sys": sys}
    exec("def here():\n    return sys._getframe()\n", ns)
    return ns["here"]()


def test_frames_of_numba_and_llvmlite_are_recognised():
    assert in_jit_compiler(_frame_in("numba.core.compiler"))
    assert in_jit_compiler(_frame_in("llvmlite.binding.executionengine"))
    assert not in_jit_compiler(_frame_in("lumped.models.kernels"))
    assert not in_jit_compiler(_frame_in("numbat"))
    assert not in_jit_compiler(None)


def test_frames_of_a_garbage_collector_callback_are_recognised():
    # an exception raised in a gc callback is printed and dropped: an interrupt there is deferred
    import gc

    seen = []

    def callback(phase, info):
        seen.append(in_gc_callback(sys._getframe()))

    gc.callbacks.append(callback)
    try:
        gc.collect()
    finally:
        gc.callbacks.remove(callback)
    assert seen and all(seen)
    assert not in_gc_callback(_frame_in("pipeline.job"))
    assert not in_gc_callback(None)


def test_outside_the_compiler_the_interrupt_is_immediate():
    with pytest.raises(KeyboardInterrupt):
        handle_sigint(signal.SIGINT, _frame_in("pipeline.job"))


SCRIPT = textwrap.dedent("""
    import os, signal, sys, time
    from pipeline.interrupts import deferred_during_jit
    ns = {"__name__": "llvmlite.binding.fake", "time": time, "os": os, "signal": signal}
    # the fake compile notes its own end, inside its frame (where an interrupt is still deferred)
    exec("def compile_for(s):\\n    os.kill(os.getpid(), signal.SIGINT)\\n    t0 = time.perf_counter()\\n"
         "    while time.perf_counter() - t0 < s:\\n        pass\\n    ns['done'] = time.perf_counter()\\n", ns)
    ns["ns"] = ns
    interrupted = None  # [s] after the start; printed only once no signal can arrive
    with deferred_during_jit():
        t0 = time.perf_counter()
        try:
            ns["compile_for"](0.4)  # the interrupt arrives in here and is deferred
            while time.perf_counter() - t0 < 10:
                pass
        except KeyboardInterrupt:
            interrupted = time.perf_counter() - t0
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    print("compile finished", ns["done"] - t0 if "done" in ns else None)
    print("interrupted after", interrupted)
""")


def test_an_interrupt_during_a_compile_lands_after_it():
    out = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=60,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    assert out.returncode == 0, out.stderr
    compiled, interrupted = (line.split()[-1] for line in out.stdout.splitlines())
    assert compiled != "None", out.stdout  # the compile was not interrupted
    assert interrupted != "None" and float(compiled) <= float(interrupted) < float(compiled) + 5.0, out.stdout


WARM_SECONDS = 120.0  # s: the stub warm-up's length, far beyond the bounds the tests below allow


def slow_warm() -> None:
    """A worker warm-up (Engine's ``warm``) that notes its worker's pid in the folder SUSPOPT_TEST_WARM_DIR
    names, then takes :data:`WARM_SECONDS`, as a cold compile on a loaded machine can."""
    (Path(os.environ["SUSPOPT_TEST_WARM_DIR"]) / str(os.getpid())).write_text("")
    time.sleep(WARM_SECONDS)


def _warming(folder: Path, proc=None, timeout: float = 120.0) -> int:
    """The pid of the first worker in :func:`slow_warm`, once it is there (a cold seed's warm-ups take its
    lock one at a time: the other worker waits for it, in its setup too); ``proc``: the job's process, which
    must not end meanwhile."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        pids = [int(f.name) for f in folder.iterdir() if f.name.isdigit()]
        if pids:
            return pids[0]
        if proc is not None and proc.poll() is not None:
            pytest.fail(f"the job ended before its workers warmed up: {proc.stderr.read()}")
        time.sleep(0.05)
    pytest.fail(f"the workers did not start their warm-up within {timeout:g} s")


def _gone(pids, timeout: float = 10.0) -> list[int]:
    """The processes of ``pids`` still alive (zombies count as gone) after up to ``timeout`` [s]."""
    deadline = time.monotonic() + timeout
    while True:
        alive = []
        for pid in pids:
            try:
                if psutil.Process(pid).status() != psutil.STATUS_ZOMBIE:
                    alive.append(pid)
            except psutil.NoSuchProcess:
                pass
        if not alive or time.monotonic() > deadline:
            return alive
        time.sleep(0.1)


def test_closing_the_engine_while_its_workers_warm_up_stops_them_at_once(tmp_path, monkeypatch):
    # Engine.close used to wait for the start under way, which waits for every worker's warm-up
    from pipeline.engine import Engine

    monkeypatch.setenv("SUSPOPT_CACHE_DIR", str(tmp_path / "cache"))  # the workers inherit both
    monkeypatch.setenv("SUSPOPT_TEST_WARM_DIR", str(tmp_path))
    engine = Engine(workers=2, warm=f"{__name__}:slow_warm")
    before = {p.pid for p in psutil.Process().children(recursive=True)}
    engine.start_in_background()
    batch = engine.submit(abs, [-1, -2])  # held by the start: never sent
    warming = _warming(tmp_path)
    workers = [p.pid for p in psutil.Process().children() if p.pid not in before and "spawn_main" in " ".join(
        p.cmdline())]
    assert warming in workers and len(workers) == 2, workers
    t0 = time.monotonic()
    engine.close()
    took = time.monotonic() - t0
    assert took < 15.0, took  # generous: it is about 0.1 s; waiting would be WARM_SECONDS
    assert not _gone(workers), "a worker outlived the engine's close"
    assert batch.futures is None and not engine.started


JOB = """
schema = "suspopt.run/1"
[optimisation]
cases = ["qc_linear_random", "hc_linear"]
landscape = true
landscape_n = 20
duration_scale = 0.5
[verification]
manoeuvres = ["iso3888_1_dlc"]
shorten = 0.25
workers = 2
[[verification.sets]]
name = "initial"
front = { spring = "linear", damper = "nonlinear" }
rear = { spring = "nonlinear", damper = "nonlinear" }
[[verification.sets]]
name = "linear optimum"
front_case = "qc_linear_random"
rear_case = "hc_linear"
"""

# the job of ``suspopt run`` with its workers' warm-up replaced by slow_warm (this module, found on the
# path the workers inherit)
RUN = """
import sys
sys.path.insert(0, {tests!r})
import pipeline.job as job
init = job._FullCarRuns.__init__
def with_slow_warm(self, *args, **kwargs):
    init(self, *args, **kwargs)
    self.engine.warm = "test_interrupts:slow_warm"
job._FullCarRuns.__init__ = with_slow_warm
from pipeline.cli import main
sys.exit(main(["run", {cfg!r}, "--out", {out!r}, "--quiet"]))
"""


@pytest.mark.slow
def test_ctrl_c_while_the_workers_warm_up_ends_the_job_at_once(tmp_path):
    cfg, out = tmp_path / "run.toml", tmp_path / "out"
    cfg.write_text(JOB)
    env = dict(os.environ, SUSPOPT_CACHE_DIR=str(tmp_path / "cache"), SUSPOPT_TEST_WARM_DIR=str(tmp_path))
    code = RUN.format(tests=str(Path(__file__).parent), cfg=str(cfg), out=str(out))
    # the child gets the default SIGINT disposition even when the tests run as a background job
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        warming = _warming(tmp_path, proc)
        family = [p.pid for p in psutil.Process(proc.pid).children(recursive=True)]
        assert warming in family
        t0 = time.monotonic()
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=WARM_SECONDS / 2)
        took = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, err
    assert took < 20.0, took  # generous: about 2 s; waiting for the warm-up would be WARM_SECONDS
    assert not _gone(family), "a process of the job outlived it"
    doc = json.loads((out / "summary.json").read_text())
    assert doc["status"] == "interrupted" and doc["missing"], doc
    assert not list(out.rglob("*.part"))
