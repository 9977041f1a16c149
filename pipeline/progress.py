"""A small progress display for long commands (no dependency): a live line on a terminal, plain lines in
a log."""

from __future__ import annotations

import sys
import time


class Progress:
    """``Progress("optimising qc_linear_random").update("it 3 f=1.23")`` ... ``.done("finished")``."""

    def __init__(self, label: str, stream=None, enabled: bool = True):
        self.label = label
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.t0 = time.perf_counter()
        self._last = 0.0
        self._width = 0

    def update(self, text: str, force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if self.tty:
            line = f"\r{self.label}: {text} [{now - self.t0:5.1f} s]"
            pad = max(0, self._width - len(line))
            self._width = len(line)
            self.stream.write(line + " " * pad)
            self.stream.flush()
        elif force or now - self._last >= 1.0:
            self.stream.write(f"{self.label}: {text} [{now - self.t0:.1f} s]\n")
            self.stream.flush()
            self._last = now

    def done(self, text: str) -> None:
        if not self.enabled:
            return
        if self.tty:
            self.stream.write("\r" + " " * self._width + "\r")
        self.stream.write(f"{self.label}: {text} [{time.perf_counter() - self.t0:.1f} s]\n")
        self.stream.flush()
