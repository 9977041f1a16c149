"""Ctrl-C during a JIT compile is deferred until the compile returns (pipeline.interrupts)."""

import signal
import subprocess
import sys
import textwrap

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
