"""The schedule of ``suspopt run`` (pipeline.job): the order of the cases, the choice of the next case while
kernels compile in the background, and the background compile's progress read without waiting. The
schedule of a whole job (sets submitted as their cases finish, figures on the workers) is checked on the
quick job in tests/test_pipeline.py."""

import subprocess
import sys
import time

from lumped.study.cases import load_case
from pipeline.config import load_config
from pipeline.job import _KernelWarmup, _next_case, build_sets, case_order

DEFAULT_ORDER = ["qc_linear_random", "hc_linear", "qc_nonlinear_damper", "hc_nonlinear", "hc_roll", "qc_linear_chirp"]


def _niceness(_):
    """The OS niceness of the thread running this (an engine task)."""
    import os

    return os.getpriority(os.PRIO_PROCESS, 0)


class _Compiling:
    """A stand-in for the background compile: the kernels of ``models`` are still compiling."""

    def __init__(self, *models):
        self.models = set(models)

    def pending(self, model):
        return model in self.models


def test_the_cases_run_in_the_order_the_sets_need_them():
    # the linear optimum's two cases, then the nonlinear optimum's (hc_roll after hc_nonlinear, its
    # previous), then the chirp case, which feeds no set
    config = load_config()
    assert list(config.cases) != DEFAULT_ORDER
    assert case_order(config) == DEFAULT_ORDER


def test_a_case_whose_kernels_compile_lets_a_ready_case_go_first():
    cases = {n: load_case(n) for n in DEFAULT_ORDER}
    nothing = _Compiling()
    assert _next_case(DEFAULT_ORDER, cases, nothing) == "qc_linear_random"
    # every case's kernels compile (the start of a cold run): the first case waits for its own
    assert _next_case(DEFAULT_ORDER, cases, _Compiling("quarter", "half")) == "qc_linear_random"
    # the half car still compiles: the quarter-car cases go first, in the order of preference ...
    half = _Compiling("half")
    rest = DEFAULT_ORDER[1:]
    assert _next_case(rest, cases, half) == "qc_nonlinear_damper"
    rest = [n for n in rest if n != "qc_nonlinear_damper"]
    assert _next_case(rest, cases, half) == "qc_linear_chirp"
    # ... and when only half-car cases remain, the first waits
    rest = [n for n in rest if n != "qc_linear_chirp"]
    assert _next_case(rest, cases, half) == "hc_linear"
    # a case never runs before its previous case
    assert _next_case(["hc_roll", "hc_nonlinear"], cases, nothing) == "hc_nonlinear"


def test_a_set_is_built_as_soon_as_its_cases_are_done():
    config = load_config()
    done = {}
    assert [s.name for s in build_sets(config, done, ready_only=True)] == ["initial", "initial, linearised"]
    from lumped.vehicle.suspension_set import AxleSetting

    class _Result:
        axle_setting = AxleSetting()

    for name in ["qc_linear_random", "hc_linear"]:
        done[name] = _Result()
    assert [s.name for s in build_sets(config, done, ready_only=True)] == ["initial", "linear optimum",
                                                                          "initial, linearised"]


def test_the_background_compile_is_followed_without_waiting():
    # a stand-in for the compile process: it reports the quarter car at once and the half car later
    w = _KernelWarmup([])
    w.todo = ["quarter", "half"]
    w.proc = subprocess.Popen([sys.executable, "-c", "import time; print('quarter', flush=True); time.sleep(1.0); "
                               "print('half', flush=True)"], stdout=subprocess.PIPE, bufsize=0)
    try:
        deadline = time.time() + 30
        while w.pending("quarter") and time.time() < deadline:
            time.sleep(0.02)
        assert not w.pending("quarter")
        t0 = time.perf_counter()
        assert w.pending("half")  # not done yet, and asking does not wait for it
        assert time.perf_counter() - t0 < 0.5
        w.wait("half")
        assert not w.pending("half")
    finally:
        w.close()
    assert w.proc is None


def test_a_workers_case_figures_are_the_ones_drawn_in_process(tmp_path):
    """A case's figures drawn by an engine worker (pipeline.case_job.figures_task: the result sent without
    its problem and responses, which the worker rebuilds from the case and the vehicle, on one numba
    thread, loading the kernels this process cached) are the PNG files this process draws, byte for
    byte; a second task for the same claim draws nothing, and its batch's done callback is called. The
    worker runs at the niceness the engine was given."""
    from dataclasses import replace

    from pipeline.case_job import figures_payload, figures_task, optimise_case
    from pipeline.engine import Engine
    from pipeline.job import shorten_case

    case = shorten_case(load_case("hc_nonlinear"), 0.2)
    case = replace(case, landscape={**case.landscape, "n": 4})
    result, _, doc = optimise_case(case, tmp_path / "here")
    payload = figures_payload(result, tmp_path / "there", None, ("png",), claim="test")
    assert payload["result"].problem is None and payload["result"].optimum_response is None
    with Engine(workers=1, nice=10) as engine:
        [drawn] = engine.submit(figures_task, [payload]).gather()
        called = []
        batch = engine.submit(figures_task, [payload])
        batch.add_done_callback(lambda: called.append(time.time()))  # (the job's schedule rule uses this)
        [again] = batch.gather()
        deadline = time.time() + 10.0
        while not called and time.time() < deadline:  # called in a thread of the Dask client
            time.sleep(0.01)
        assert len(called) == 1
        assert engine.worker_pids() and engine.timings[0].pid in engine.worker_pids()
        # the worker runs its tasks at the niceness asked for (suspopt run's: below its main process)
        assert engine.map(_niceness, [None]) == [10]
    assert drawn["files"] == doc["figures"] and len(drawn["files"]) == 5
    for f in drawn["files"]:
        assert (tmp_path / "there" / f).read_bytes() == (tmp_path / "here" / f).read_bytes(), f
    assert again == {"claimed_elsewhere": True}


class _StubBatch:
    """A stand-in for an engine batch of one task: finished when told, then calls its done callbacks."""

    def __init__(self, name):
        self.name, self.finished, self.done, self.callbacks = name, False, False, []

    def add_done_callback(self, fn):
        self.callbacks.append(fn)

    def finish(self):
        self.finished = True
        for fn in self.callbacks:
            fn()

    def poll(self, on_result=None):
        return 0


class _StubEngine:
    """A local engine of two workers that records what is submitted to it."""

    scheduler, workers, started = None, 2, True

    def __init__(self):
        self.sent = []

    def submit(self, fn, payloads, shared=None, priority=0):
        batch = _StubBatch(payloads[0])
        self.sent.append((fn.__name__, payloads[0], priority, batch))
        return batch


class _StubRuns:
    """The job's full-car runs as _CaseFigures sees them: their engine, lock and whether a run waits or runs."""

    def __init__(self):
        import threading

        self.engine, self.lock, self.closing, self.runs = _StubEngine(), threading.Lock(), False, []

    def busy(self):
        return not all(b.finished for b in self.runs)


def test_a_case_figure_task_goes_to_the_workers_only_while_no_run_waits():
    """While the cases run, a finished case's figure task is sent only when no full-car run waits or
    runs, one at a time (the main process keeps a core), each at a priority below the runs; the next is
    sent when one finishes and the runs are still idle; once the cases are done every remaining one goes;
    nothing is sent to an engine that is closing."""
    from pipeline.job import _CaseFigures

    runs = _StubRuns()
    figures = _CaseFigures(None, None, None, None, runs)
    assert figures.SEND == "idle" and figures.idle_tasks == 1
    figures.to_send = [(f"case {k}", ("item", k)) for k in range(4)]
    runs.runs = [_StubBatch("run 0")]
    figures.send_if_idle()
    assert runs.engine.sent == []  # a run waits or runs
    runs.runs[0].finish()
    figures.send_if_idle()  # (called as each run finishes)
    figures.send_if_idle()
    assert [(fn, p, prio) for fn, p, prio, _ in runs.engine.sent] == [("figures_task", "case 0", -1)]
    runs.runs.append(_StubBatch("run 1"))  # a set's runs submitted while the figures are drawn
    runs.engine.sent[0][3].finish()  # the figure task's own callback: a run waits, so nothing goes
    assert len(runs.engine.sent) == 1
    runs.runs[1].finish()
    figures.send_if_idle()
    assert [p for _, p, _, _ in runs.engine.sent] == ["case 0", "case 1"]
    runs.engine.sent[1][3].finish()  # no run: the next one goes at once
    assert [p for _, p, _, _ in runs.engine.sent] == ["case 0", "case 1", "case 2"]
    figures.send()  # the cases are done: the rest at once, whatever is in flight
    assert [p for _, p, _, _ in runs.engine.sent] == ["case 0", "case 1", "case 2", "case 3"]
    assert all(prio == _CaseFigures.PRIORITY < 0 for _, _, prio, _ in runs.engine.sent)
    assert [item for _, item in figures.tasks] == [("item", k) for k in range(4)]
    closing = _StubRuns()
    late = _CaseFigures(None, None, None, None, closing)
    late.to_send = [("case 9", ("item", 9))]
    closing.closing = True
    late.send_if_idle()
    late.send()
    assert closing.engine.sent == []
