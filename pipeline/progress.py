"""Progress of the long commands (``suspopt run``, ``optimise``, ``verify``): bars with elapsed time and an
estimate of the time left, one row per phase (the cases, the current case's iterations, its landscape and
figures, the verification runs), drawn by ``rich`` on a terminal.

Why rich (and not tqdm): several bars live at once (the run's cases, the case being optimised, its
landscape), and messages have to appear above them without tearing the display; rich's ``Progress`` does
both, with a time-remaining column, on a console bound to stderr. Where stderr is not a terminal (a CI
log, a pipe) nothing is drawn, so logs stay clean; ``verbose`` then prints one plain line per finished
step (and per progress note, at most one a second), and ``quiet`` silences everything.
"""

from __future__ import annotations

import sys
import time

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    SpinnerColumn,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.progress import Progress as _RichProgress


class Progress:
    """The display of one command. Use as a context manager; :meth:`bar` adds a row.

    ``enabled=False`` (``--quiet``) shows nothing; ``verbose`` (``--verbose``) adds plain lines where no
    live display can be drawn; ``stream`` is where it goes (stderr by default); ``live`` forces the live
    display on or off (default: on a terminal only).
    """

    def __init__(self, enabled: bool = True, verbose: bool = False, stream=None, live: bool | None = None):
        self.enabled = enabled
        self.stream = stream or sys.stderr
        self.console = Console(file=self.stream, highlight=False, soft_wrap=True,
                               force_terminal=live if live else None)
        self.live = enabled and (self.console.is_terminal if live is None else live)
        self.verbose = enabled and verbose
        self._rich: _RichProgress | None = None
        self._depth = 0

    def __enter__(self) -> Progress:
        if self._depth == 0 and self.live:
            self._rich = _RichProgress(
                SpinnerColumn(), TextColumn("{task.description}"), BarColumn(bar_width=28), MofNCompleteColumn(),
                TextColumn("[dim]elapsed[/]"), TimeElapsedColumn(), TextColumn("[dim]left[/]"),
                TimeRemainingColumn(), TextColumn("{task.fields[info]}"), console=self.console,
                refresh_per_second=5)
            self._rich.start()
        self._depth += 1
        return self

    def __exit__(self, *exc) -> None:
        self._depth -= 1
        if self._depth == 0 and self._rich is not None:
            self._rich.stop()
            self._rich = None

    def bar(self, label: str, total: int | None = None, start: bool = True) -> Bar:
        """A row ``label`` counting to ``total`` steps (None: no bar, the elapsed time and a note only);
        ``start``: its clock runs from now (False: the row waits, shown in its place, until
        :meth:`Bar.start`)."""
        return Bar(self, label, total, start)

    def note(self, text: str) -> None:
        """A line above the bars (on a terminal), or in the log when verbose.

        ``text``: the line.
        """
        if self._rich is not None:
            self._rich.console.print(text, markup=False)
        elif self.verbose:
            self.stream.write(text + "\n")
            self.stream.flush()


class Bar:
    """One row of a :class:`Progress`: ``advance()`` a step, ``update(text)`` its note, ``done(text)``.

    ``owner``: the display the row belongs to; ``label``: the row's label; ``total``: the steps to count to
    (None: no bar, the elapsed time and a note only); ``start``: the row's clock runs from now (False: it
    waits, with the note "waiting", until :meth:`start`).
    """

    def __init__(self, owner: Progress, label: str, total: int | None, start: bool = True):
        self.owner, self.label, self.total = owner, label, total
        self.t0 = time.perf_counter()
        self._last_line = 0.0
        self._task = None
        if owner._rich is not None:
            self._task = owner._rich.add_task(label, total=total, info="" if start else "waiting", start=start)

    def start(self) -> None:
        """Start the clock of a row made waiting (``start=False``)."""
        self.t0 = time.perf_counter()
        if self._task is not None:
            self.owner._rich.update(self._task, info="")
            self.owner._rich.start_task(self._task)

    def child(self, label: str, total: int | None = None, start: bool = True) -> Bar:
        """Another row on the same display (e.g. the landscape of the case this row shows).

        ``label``: the new row's label; ``total``: its steps (None: no bar); ``start``: as for
        :meth:`Progress.bar`.
        """
        return self.owner.bar(label, total, start)

    def update(self, text: str = "", force: bool = False, advance: int = 0) -> None:
        """Set the row's note (on a terminal), or log it when verbose (at most a line a second unless
        ``force``).

        ``text``: the note; ``force``: log the line even if one was logged less than a second ago; ``advance``:
        steps done since the last call.
        """
        o = self.owner
        if self._task is not None:
            o._rich.update(self._task, advance=advance, info=text)
        elif o.verbose and text:
            now = time.perf_counter()
            if force or now - self._last_line >= 1.0:
                o.note(f"{self.label}: {text} [{now - self.t0:.1f} s]")
                self._last_line = now

    def advance(self, steps: int = 1, text: str = "") -> None:
        """``steps`` more steps done, with the note ``text`` (logged at once when verbose).

        ``steps``: the steps done; ``text``: the note.
        """
        self.update(text, force=True, advance=steps)

    def set(self, completed: int, total: int | None = None, text: str = "") -> None:
        """``completed`` steps of ``total`` (the total may be learnt only now).

        ``text``: the note.
        """
        if total is not None:
            self.total = total
        if self._task is not None:
            self.owner._rich.update(self._task, completed=completed, total=self.total, info=text)
        elif text:
            self.update(text)

    def done(self, text: str) -> None:
        """The row is finished: full bar, ``text`` as its note (and one line in a verbose log)."""
        o = self.owner
        if self._task is not None:
            task = o._rich.tasks[[t.id for t in o._rich.tasks].index(self._task)]
            total = task.total if task.total is not None else max(task.completed, 1)
            o._rich.update(self._task, total=total, completed=total, info=text)
            o._rich.stop_task(self._task)
        elif o.verbose:
            o.note(f"{self.label}: {text} [{time.perf_counter() - self.t0:.1f} s]")


def quiet() -> Progress:
    """A display that shows nothing (for library calls and tests)."""
    return Progress(enabled=False)


def search_callbacks(progress: Bar | None, word: str):
    """(on_iteration, on_stage) for :func:`lumped.study.search.minimise_global`'s ``progress`` and
    ``stage_progress`` that update the bar ``progress`` (None: they do nothing); ``word`` names the search
    in the iteration line, e.g. "shape" or "robust"."""
    def on_iteration(it):
        if progress is not None:
            progress.update(f"{word} iteration {it.k:3d}  objective {it.value:.5f}  ({it.n_evaluations} designs)")

    def on_stage(line):
        if progress is not None:
            progress.update(line, force=True)

    return on_iteration, on_stage
