"""Ctrl-C that never lands inside the JIT compiler.

numba compiles through llvmlite, which calls back into Python through ctypes (its object cache). Python runs
signal handlers between bytecodes, so a SIGINT during a compile raises KeyboardInterrupt inside such a
callback; ctypes can only print "Exception ignored" and hand LLVM a garbage buffer, and the process then dies
of a segmentation fault, leaving summary.json at status "running" (observed in the interrupted-run test).
While a command runs, :func:`deferred_during_jit` installs a SIGINT handler that raises KeyboardInterrupt as
usual, except when the interrupted frame is inside numba or llvmlite: then it re-sends SIGINT to the process a
moment later, until the compile has returned and the interrupt can land in our own code. The same holds for a
garbage-collector callback (``gc.callbacks``; the Dask scheduler of a job's local cluster installs one in the
main process): Python prints an exception raised there as "Exception ignored" and goes on, so an interrupt
landing in it would be lost and the job would run to its end (observed in the interrupted-run test).
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from collections.abc import Iterator
from types import FrameType

JIT_PACKAGES = ("numba", "llvmlite")
RETRY_DELAY = 0.05  # [s] between a deferred interrupt and its re-delivery


def in_jit_compiler(frame: FrameType | None) -> bool:
    """Whether ``frame`` or any frame that called it runs code of numba or llvmlite.

    ``frame``: the frame a signal interrupted (the handler's second argument); None means no frame."""
    while frame is not None:
        module = frame.f_globals.get("__name__", "")
        if module.split(".", 1)[0] in JIT_PACKAGES:
            return True
        frame = frame.f_back
    return False


def in_gc_callback(frame: FrameType | None) -> bool:
    """Whether ``frame`` or any frame that called it runs a garbage-collector callback (``gc.callbacks``),
    where an exception is printed and dropped.

    ``frame``: the frame a signal interrupted (None means no frame)."""
    import gc

    codes = {getattr(getattr(cb, "__func__", cb), "__code__", None) for cb in gc.callbacks}
    codes.discard(None)
    while frame is not None and codes:
        if frame.f_code in codes:
            return True
        frame = frame.f_back
    return False


def _redeliver() -> None:
    os.kill(os.getpid(), signal.SIGINT)


def handle_sigint(signum: int, frame: FrameType | None) -> None:
    """The SIGINT handler: KeyboardInterrupt, or a re-delivery in :data:`RETRY_DELAY` when ``frame`` is
    inside the JIT compiler or a garbage-collector callback.

    ``signum``: the signal number (SIGINT); ``frame``: the interrupted frame."""
    if in_jit_compiler(frame) or in_gc_callback(frame):
        timer = threading.Timer(RETRY_DELAY, _redeliver)
        timer.daemon = True
        timer.start()
        return
    raise KeyboardInterrupt


@contextlib.contextmanager
def deferred_during_jit() -> Iterator[None]:
    """Install :func:`handle_sigint` for the block (main thread only, and only where SIGINT has Python's
    default handler: an ignored SIGINT, as in a background job, stays ignored)."""
    if threading.current_thread() is not threading.main_thread() \
            or signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        yield
        return
    signal.signal(signal.SIGINT, handle_sigint)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
