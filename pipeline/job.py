"""The optimise-then-verify pipeline (``suspopt run``).

1. Optimise the configured cases on the lumped models (the paper's six by default), with landscapes and
   inspection figures per case (``cases/<name>/``).
2. Build the suspension sets to verify ("initial", "linear optimum", "nonlinear optimum") from the case
   optima.
3. Run every set through every manoeuvre on the PyBullet full car, on the engine of
   :mod:`pipeline.engine` (a local Dask cluster or an existing one), each run
   recorded to MCAP (``verification/<manoeuvre>__<set>.mcap``).
4. One rerun recording per manoeuvre overlaying the sets (``verification/<manoeuvre>.rrd``), comparison
   figures (paper Fig. 36-39), ``summary.json`` and a self-contained ``report.html``.

With early start (the default) the steps overlap, so that the main process's chain of cases, comparison
and outputs, the job's critical path, carries no other work: the cases run in the order the sets need
them, each set's full-car runs start as soon as its cases are done, and the cases' figures are drawn,
once the cases are done, by the engine's local workers at a priority below the runs and by this process
where it would otherwise wait (docs/performance.md, "The schedule of suspopt run").

``summary.json`` is rewritten (atomically) after every step with ``status`` "running", and at the end
with "complete", "interrupted" (Ctrl-C) or "failed", and the list of outputs still ``missing``; so an
interrupted run leaves readable outputs and says what is not there. Its layout is the JSON Schema
``pipeline/data/summary.schema.json``.

The run folder tells the truth: every output is written under a temporary name and renamed when complete
(:mod:`pipeline.outputs`), ``summary.json`` lists each output of this run in ``files`` with its status,
size, SHA-256 and the digest of the inputs and code that produced it, and ``missing`` lists what is not
there. One writer at a time holds the folder's lock; a run that was killed leaves the lock record
unreleased, which the next run reports. A new run into a folder that holds an earlier run first removes
that run's outputs (a clean folder); ``resume=True`` instead keeps every output whose inputs and code
digest match and redoes the rest. The local cluster's workers die with the parent process.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import threading
import time
from dataclasses import replace
from pathlib import Path

from lumped.provenance import provenance
from lumped.study.cases import CaseResult, load_case
from lumped.vehicle.suspension_set import AxleSetting, SuspensionSet
from pipeline.case_job import CLAIM_SUFFIX, optimise_case
from pipeline.config import RunConfig, load_config
from pipeline.outputs import (
    PARTIAL_SUFFIX,
    OutputLock,
    file_digest,
    file_stem,
    freeze_json,
    prepare_out_dir,
    unique_stems,
    write_json,
)
from pipeline.outputs import inputs_digest as _digest
from pipeline.outputs import vehicle_digest as _vehicle_digest
from pipeline.plain import jsonable
from pipeline.summary import COMPARED, SUMMARY_SCHEMA


def shorten_case(case, scale: float):
    """The case with its run (and a chirp road's sweep) shortened by ``scale`` [-]; the transient cut keeps
    its proportion but at least 1 s of run remains after it."""
    if scale >= 1.0:
        return case
    duration = case.duration * scale
    cut = min(case.transient_cut * scale, max(0.0, duration - 1.0))
    road = dict(case.road)
    if road.get("type") == "chirp":
        road["duration"] = road["duration"] * scale
    return case.with_options(duration=duration, transient_cut=cut, road=road)


def _verify_task(task: dict) -> dict:
    """One full-car run in a worker (a verification run or a cross-fidelity ride run): record to MCAP,
    return the summary (plain data). A failed run (a
    plausibility guard, a blow-up, a set the full car cannot run) is reported in its summary (``failed``,
    ``error``) and the job goes on with the other runs (:func:`pipeline.series.run_recorded`)."""
    from pipeline.series import run_recorded

    return {"manoeuvre": task["manoeuvre"], "set": task["set"]["name"], "mcap": task["mcap"],
            "inputs": task["inputs"], **run_recorded(task)}


class _State:
    """The summary document, rewritten after every step, and the record of every output file."""

    def __init__(self, out: Path, config: RunConfig, previous: dict | None = None, timeline: list | None = None):
        self.out = out
        self.t0 = time.perf_counter()
        self.t0_wall = time.time()
        self.timeline = timeline  # the schedule, when asked for (run_pipeline's ``timeline``)
        prov = provenance()
        self.doc = {"schema": SUMMARY_SCHEMA, "status": "running", "software_version": prov["software_version"],
                    "git_commit": prov["git_commit"], "git_dirty": prov["git_dirty"],
                    "config": jsonable(config.raw), "config_source": config.source,
                    "cases": {}, "sets": {}, "verification": {}, "comparison": {},
                    "outputs": {"figures": [], "rrd": [], "mcap": [], "report": None}, "files": {},
                    "missing": [], "reused": [], "failed_runs": [], "timings_s": {}, "error": None}
        self.expected: list[str] = []
        self.previous = previous or {}  # the summary of the earlier run in this folder (resume)
        self.frozen: dict = {}  # final parts of the document, serialised once (pipeline.outputs.dumps_json)

    def event(self, what: str, where: str, start: float, end: float, cpu: float | None = None) -> None:
        """Note in the timeline (if one is kept) that ``what`` ran in ``where`` ("main", "worker <pid>") from
        ``start`` to ``end`` (time.time() [s]), using ``cpu`` [s] of its process's CPU time (None: not
        measured)."""
        if self.timeline is not None:
            self.timeline.append({"what": what, "where": where, "start": start - self.t0_wall,
                                  "end": end - self.t0_wall, "cpu": cpu})

    @staticmethod
    def clock() -> tuple[float, float]:
        """Now, for :meth:`since`: the wall clock (time.time()) and this process's CPU time [s]."""
        return time.time(), time.process_time()

    def since(self, what: str, mark: tuple[float, float]) -> float:
        """Note in the timeline that ``what`` ran in this process from ``mark`` (:meth:`clock`) to now;
        returns its wall time [s]."""
        end = time.time()
        self.event(what, "main", mark[0], end, time.process_time() - mark[1])
        return end - mark[0]

    def task_event(self, what: str, timing) -> None:
        """Note an engine task ``what`` in the timeline from its :class:`pipeline.engine.TaskTiming`."""
        if timing is not None:
            self.event(what, f"worker {timing.pid}" if timing.pid != os.getpid() else "main", timing.start,
                       timing.end, timing.cpu)

    def expect(self, *paths: str):
        self.expected.extend(paths)

    def add_file(self, rel: str, inputs: str, reused: bool = False) -> None:
        """Record an output of this run that is complete on disk (``inputs``: digest of what made it)."""
        path = self.out / rel
        self.doc["files"][rel] = {"status": "complete", "bytes": path.stat().st_size, "sha256": file_digest(path),
                                  "inputs": inputs}
        if reused:
            self.doc["reused"].append(rel)

    def reusable(self, rel: str, inputs: str) -> bool:
        """True if the earlier run in this folder wrote ``rel`` completely from the same inputs and code, and
        the file is still what it wrote."""
        old = self.previous.get("files", {}).get(rel)
        path = self.out / rel
        return bool(old and old.get("status") == "complete" and old.get("inputs") == inputs and path.is_file()
                    and path.stat().st_size == old.get("bytes") and file_digest(path) == old.get("sha256"))

    def freeze(self, *keys: str) -> None:
        """Serialise the part of the document at ``keys`` (e.g. "cross_fidelity", the ride) once: it is final,
        and the later saves take its text (the final save serialises the whole document again)."""
        path, entry = freeze_json(self.doc, *keys)
        self.frozen[path] = entry

    def save(self, final: bool = False):
        done = {r for r, f in self.doc["files"].items() if f["status"] == "complete"}
        self.doc["missing"] = [p for p in self.expected if p not in done or not (self.out / p).is_file()]
        self.doc["timings_s"]["total"] = time.perf_counter() - self.t0
        write_json(self.out / "summary.json", self.doc, None if final else self.frozen)

    def finish(self, status: str, error: str | None = None):
        self.doc["status"] = status
        self.doc["error"] = error
        self.save(final=True)


def _case_entry(result: CaseResult, doc: dict, out_rel: str) -> dict:
    o = result.optimisation
    return {"title": result.case.title, "paper": result.case.paper, "model": result.case.model,
            "variables": list(result.case.design.names), "start": doc["start"], "optimum": doc["optimum"],
            "start_terms": doc["start_terms"], "optimum_terms": doc["optimum_terms"],
            "objective_start": result.objective.combine(result.start_terms), "objective_optimum": o.value,
            "success": o.success, "message": o.message, "method_success": o.method_success, "gap": o.gap,
            "best_evaluated": doc["optimisation"]["best_evaluated"],
            "external_best": doc["optimisation"]["external_best"],
            "global_stage": ({k: v for k, v in doc["optimisation"]["global_stage"].items() if k != "wall_time_s"}
                             if doc["optimisation"]["global_stage"] else None),
            "local_optima": doc["optimisation"]["local_optima"], "n_iterations": len(o.iterations) - 1,
            "n_evaluations": len(o.evaluations), "start_metrics": doc["start_metrics"],
            "optimum_metrics": doc["optimum_metrics"], "comparison": doc["comparison"],
            "axle": result.axle, "axle_setting": doc["axle_setting"], "previous": result.case.previous,
            "result_file": f"{out_rel}/result.json",
            "figures": [f"{out_rel}/{f}" for f in doc["figures"]], "landscape": doc.get("landscape", {}).get(
                "grid_minimum"), "wall_time_s": result.timings.get("total")}


def case_name(entry: str) -> str:
    """The case name of a configuration entry, which may be a shipped name or a case file's path."""
    return load_case(entry).name


def set_cases(spec) -> list[str]:
    """The names of the cases whose optima a set of the configuration (``spec``) takes (none for a set with
    its suspension given)."""
    if spec.suspension is not None:
        return []
    return [case_name(c) for c in (spec.front_case, spec.rear_case) if c is not None]


def build_sets(config: RunConfig, results: dict[str, CaseResult], ready_only: bool = False) -> list[SuspensionSet]:
    """The suspension sets of ``config`` from the case results (keyed by case name; a set may name its
    case by path, as the case list may).

    ``config``: the run configuration; ``results``: the case results; ``ready_only``: only the sets whose
    cases are all in ``results`` (with none: the sets that take no case optimum, buildable before any case
    has run).
    """
    sets = []
    for spec in config.sets:
        if ready_only and not all(c in results for c in set_cases(spec)):
            continue
        if spec.suspension is not None:
            sets.append(SuspensionSet(spec.name, spec.suspension.front, spec.suspension.rear))
            continue
        axles = {}
        for axle in ("front", "rear"):
            fixed = getattr(spec, axle)
            case = getattr(spec, f"{axle}_case")
            if case is not None:
                axles[axle] = results[case_name(case)].axle_setting
            else:
                axles[axle] = fixed if fixed is not None else AxleSetting()
        sets.append(SuspensionSet(spec.name, axles["front"], axles["rear"]))
    return sets


def case_order(config: RunConfig) -> list[str]:
    """The names of the configured cases in the order the job runs them when nothing else decides: the
    cases of the suspension sets first, set by set in the configured order (so each set's full-car runs can
    start as soon as its cases are done), each after the case named in its ``previous`` when the job runs
    that too; then the cases that feed no set, in the configured order.

    ``config``: the run configuration.
    """
    cases = {case_name(c): load_case(c) for c in config.cases}
    order: list[str] = []

    def add(name: str) -> None:
        if name in order or name not in cases:
            return
        if cases[name].previous:
            add(case_name(cases[name].previous))
        order.append(name)

    for spec in config.sets:
        for name in set_cases(spec):
            add(name)
    for name in cases:
        add(name)
    return order


def run_pipeline(config: RunConfig | str | Path | None = None, out_dir: str | Path = "out/run",
                 progress=True, resume: bool = False, notify=None, early_start: bool = True,
                 timeline: list | None = None) -> dict:
    """Run the whole job and return the summary document (also written to ``out_dir/summary.json``).

    ``progress`` is a :class:`pipeline.progress.Progress` display, or True / False for the default display
    or none. ``resume`` keeps the outputs of an earlier run in ``out_dir`` whose inputs and code match (see the
    module docstring); ``notify`` is called with one-line messages for the user (e.g. that the folder
    held a run that was killed). Raises ``OutputError`` before any work if ``out_dir`` cannot be written
    or another process is writing it.

    ``config``: the run configuration, or the path of its TOML file (None: the shipped default);
    ``early_start``: start the engine's workers and the full-car runs that need no case optimum while the
    cases run, and draw the cases' figures while the full car runs (False: one stage after the other; the
    results are the same); ``timeline``: a list to which the job appends its schedule, one dict per case,
    engine task and main-process phase ("what", "where": "main" or "worker <pid>", "start" and "end" [s]
    from the job's start), for ``benchmarks/pipeline_time.py --timeline`` (None: none kept).
    """
    from pipeline.progress import Progress

    display = progress if isinstance(progress, Progress) else Progress(enabled=bool(progress))
    config = config if isinstance(config, RunConfig) else load_config(config)
    names = _output_names(config)  # a name collision is an error before anything is written
    out = prepare_out_dir(out_dir)
    lock = OutputLock(out, f"suspopt run --out {out}").acquire()
    try:
        previous = _previous_run(out, lock, resume, notify or (lambda msg: None))
        state = _State(out, config, previous if resume else None, timeline)
        state.names = names
        for name in config.cases:
            state.expect(f"cases/{names['cases'][name]}/result.json")
        for m in config.manoeuvres:
            for s in config.sets:
                state.expect(_mcap_rel(names, m, s.name))
            if config.rrd:
                state.expect(f"verification/{names['manoeuvres'][m]}.rrd")
        if config.report:
            state.expect("report.html")
        state.save()
        try:
            with display:
                _run(config, out, state, display, early_start)
        except KeyboardInterrupt:
            state.finish("interrupted", "interrupted by the user (SIGINT); see 'missing' for what was not written")
            raise
        except BaseException as e:
            state.finish("failed", f"{type(e).__name__}: {e}")
            raise
        state.finish("complete")
        return state.doc
    finally:
        lock.release()


def _output_names(config: RunConfig) -> dict[str, dict[str, str]]:
    """File stems of the cases (by their entry in the configuration), sets and manoeuvres; two names that
    would share a file are an error, raised before any work."""
    case_names = {c: load_case(c).name for c in config.cases}
    stems = unique_stems(case_names.values(), "case")
    return {"cases": {c: stems[n] for c, n in case_names.items()},
            "sets": unique_stems([s.name for s in config.sets], "suspension set"),
            "manoeuvres": unique_stems(config.manoeuvres, "manoeuvre")}


def _mcap_rel(names, manoeuvre: str, set_name: str) -> str:
    return f"verification/{names['manoeuvres'][manoeuvre]}__{names['sets'][set_name]}.mcap"


def _previous_run(out: Path, lock: OutputLock, resume: bool, notify) -> dict | None:
    """The summary of an earlier run in ``out`` (None if there is none). A run that did not release the
    folder's lock was killed or crashed: say so. Without ``resume`` the earlier run's outputs are removed,
    so the folder holds only this run's."""
    import json

    summary = out / "summary.json"
    prev = None
    if summary.is_file():
        try:
            prev = json.loads(summary.read_text())
        except (OSError, json.JSONDecodeError):
            prev = None
    held = lock.previous
    if held and not held.get("released", True):
        notify(f"{out}: the previous run (pid {held.get('pid')}, started {held.get('started')}) did not finish: "
               f"it was killed or crashed, and its summary says "
               f"'{(prev or {}).get('status', 'nothing')}'; "
               + ("resuming from its complete outputs" if resume else "starting a clean folder "
                  "(--resume would keep its complete outputs)"))
    elif prev is not None and prev.get("status") not in ("complete", None):
        notify(f"{out}: the previous run ended '{prev.get('status')}'; "
               + ("resuming from its complete outputs" if resume else "starting a clean folder"))
    if resume or prev is None:
        return prev
    # a clean folder: remove what the earlier run wrote (and nothing else)
    old = set(prev.get("files", {})) | set(prev.get("outputs", {}).get("figures", [])) \
        | set(prev.get("outputs", {}).get("rrd", [])) | set(prev.get("outputs", {}).get("mcap", []))
    if prev.get("outputs", {}).get("report"):
        old.add(prev["outputs"]["report"])
    for c in prev.get("cases", {}).values():
        old.add(c.get("result_file", ""))
    for rel in sorted(o for o in old if o):
        p = (out / rel).resolve()
        if p.is_relative_to(out.resolve()) and p.is_file():
            p.unlink()
    for p in list(out.glob("cases/*/*" + PARTIAL_SUFFIX)) + list(out.glob("verification/*" + PARTIAL_SUFFIX)):
        p.unlink()
    summary.unlink()
    return prev


def _run(config: RunConfig, out: Path, state: _State, display, early_start: bool = True):
    from lumped.provenance import source_digest
    from lumped.vehicle.description import load_vehicle

    vehicle = load_vehicle(config.vehicle or None)
    state.doc["vehicle"] = {"name": vehicle.name, "source_file": vehicle.source_file}
    if getattr(vehicle, "load_state", None):  # vehicle descriptions with load states name them
        # the full car runs in the verification's load state; the cases in their own (the design state
        # unless a case file says otherwise)
        state.doc["vehicle"]["load_state"] = config.load_state
        state.doc["vehicle"]["design_load_state"] = vehicle.load_state
    code = source_digest()
    vehicle_digest = _vehicle_digest(vehicle)
    full_car = _FullCarRuns(config, out, state, vehicle, vehicle_digest, code)
    kernels = None
    try:  # the engine's workers and the warm-up process are closed whatever fails from here on
        models = {case_name(c): load_case(c).model for c in config.cases}
        kernels = _KernelWarmup([models[n] for n in case_order(config)] if early_start else [])
        if early_start:
            # the workers' warm-up (the full car's kernels) and the full-car runs of the sets that take no
            # case optimum go to the engine now and run beside the cases (on a resume, only if some run
            # must be made again)
            full_car.submit(build_sets(config, {}, ready_only=True), start=not state.previous)
        _run_stages(config, out, state, display, early_start, vehicle, code, vehicle_digest, full_car, kernels)
    finally:
        if kernels is not None:
            kernels.close()
        full_car.close()
        # a figure a worker was writing when the job stopped (its workers are gone now) is not an output;
        # the claims on drawing the figures (pipeline.case_job.claim_figures) are this job's, or stale
        for p in [*out.glob(f"cases/*/*{PARTIAL_SUFFIX}"), *out.glob(f"cases/*/.*{CLAIM_SUFFIX}")]:
            p.unlink(missing_ok=True)


class _KernelWarmup:
    """The lumped kernels of the cases' models compiled in a background process when numba's cache lacks
    them (the first run after an install), so that a later model's compile (the half car's, about 25
    CPU-seconds) runs while this process works through the earlier models' cases: the process compiles the
    models in the order given, and a case whose model is still compiling (:meth:`pending`) waits
    (:meth:`wait`) unless the job has another case to run meanwhile, then loads the kernels from the cache.
    It compiles the first model too, before the first case starts, so no two processes ever write a cache
    entry at the same time. Nothing starts when every kernel is cached, or when only the first model's would
    be compiled (nothing to overlap with).

    ``models``: the cases' models in the order the job needs them ("quarter" / "half"; repeats allowed).
    """

    def __init__(self, models: list[str]):
        import subprocess
        import sys

        from lumped.models.warm_kernels import compiled

        order = list(dict.fromkeys(models))
        self.todo = [m for m in order if not compiled(m)]
        self.proc = None
        self._text = b""  # what the process printed that is not a whole line yet
        if not self.todo or self.todo == order[:1]:
            self.todo = []
            return
        self.proc = subprocess.Popen([sys.executable, "-m", "lumped.models.warm_kernels", *self.todo],
                                     stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, bufsize=0)

    def _read(self, block: bool) -> None:
        """Take the models the process has reported done (each a line with its name) off ``todo``; ``block``:
        wait for the next line (else only read what is there now)."""
        import os
        import select

        fd = self.proc.stdout.fileno()
        if not block and not select.select([fd], [], [], 0.0)[0]:
            return
        chunk = os.read(fd, 4096)
        if not chunk:  # the process ended
            self.close()
            return
        self._text += chunk
        *lines, self._text = self._text.split(b"\n")
        for line in lines:
            name = line.decode().strip()
            if name in self.todo:
                self.todo = self.todo[self.todo.index(name) + 1:]

    def pending(self, model: str) -> bool:
        """Whether ``model``'s kernels are still being compiled in the background (:meth:`wait` would wait).

        ``model``: "quarter" or "half".
        """
        if model in self.todo and self.proc is not None:
            self._read(block=False)
        return model in self.todo and self.proc is not None

    def wait(self, model: str) -> None:
        """Return when ``model``'s kernels are in the cache, or when the background process ended without
        them (the case then compiles them itself).

        ``model``: the model a case is about to run.
        """
        while model in self.todo and self.proc is not None:
            self._read(block=True)

    def close(self) -> None:
        """Stop the background process if it still runs (the job ended early) and release it."""
        if self.proc is not None:
            if self.proc.poll() is None:
                self.proc.terminate()
            self.proc.wait()
            self.proc.stdout.close()
            self.proc = None
        self.todo = []


def _next_case(remaining: list[str], cases: dict, kernels: _KernelWarmup) -> str:
    """The case to run next among ``remaining`` (names in the order of preference): the first whose
    ``previous`` case is done and whose kernels are not compiling in the background, or, if every such
    case waits for a compile, the first whose ``previous`` is done.

    ``remaining``: the cases still to run; ``cases``: every case by name; ``kernels``: the background compile.
    """
    ready = [n for n in remaining
             if not cases[n].previous or case_name(cases[n].previous) not in remaining]
    return next((n for n in ready if not kernels.pending(cases[n].model)), ready[0])


def _run_stages(config: RunConfig, out: Path, state: _State, display, early_start: bool, vehicle, code: str,
                vehicle_digest: str, full_car: _FullCarRuns, kernels: _KernelWarmup) -> None:
    from lumped.study.cases import run_case

    names = state.names
    # 1. optimisation cases: with early start in the order the sets need them (case_order), each set's
    # full-car runs submitted as soon as its cases are done, and each case's figures drawn while the job
    # goes on (on the engine's workers, or in this process while the full car runs)
    t0 = time.perf_counter()
    results: dict[str, CaseResult] = {}
    case_inputs: dict[str, str] = {}
    cases, stems = {}, {}  # by case name: the case as the job runs it, its folder's name
    for entry in config.cases:
        case = shorten_case(load_case(entry), config.duration_scale)
        cases[case.name] = replace(case, landscape={**case.landscape, "n": config.landscape_n})
        stems[case.name] = names["cases"][entry]
    figures = _CaseFigures(config, out, state, display, full_car if early_start else None)
    full_car.on_record = figures.poll
    full_car.on_run_done(figures.send_if_idle)
    cases_bar = display.bar("optimisation cases", total=len(config.cases))
    rows = {n: cases_bar.child(f"  case {n}", start=False) for n in cases}  # shown in the configured order
    remaining = case_order(config) if early_start else list(cases)
    while remaining:
        case = cases[_next_case(remaining, cases, kernels)]
        remaining.remove(case.name)
        if kernels.pending(case.model):  # the figures of the cases so far are drawn while the kernels compile
            figures.draw_here()
        if kernels.pending(case.model):
            t_wait = state.clock()
            kernels.wait(case.model)
            state.since(f"wait for the {case.model} car's kernels", t_wait)
        t_case = state.clock()
        previous = case_name(case.previous) if case.previous else None
        prev = results.get(previous) if previous else None
        rel = f"cases/{stems[case.name]}"
        inputs = _digest(dataclasses.asdict(replace(case, source="")), vehicle_digest, code, config.method,
                         config.landscape, config.figures, case_inputs.get(previous), *(["svg"] if config.svg else []))
        case_inputs[case.name] = inputs
        bar = rows[case.name]
        bar.start()
        old = state.previous.get("cases", {}).get(case.name)
        files = [f"{rel}/result.json"] + (old or {}).get("figures", [])
        # (a case whose figures were still to be drawn when the earlier run stopped is not complete)
        if old and (old.get("figures") or not config.figures) and all(state.reusable(f, inputs) for f in files):
            # the same inputs and code made these files: recompute the (deterministic) optimum for the later
            # steps, keep the result file and figures; with the landscape when the first run had one, as it
            # was the global stage that seeded the search (the figures are what is saved)
            result = run_case(case, vehicle=vehicle, previous=prev, method=config.method,
                              landscape_n=config.landscape_n if config.landscape and len(case.design) >= 2 else None)
            doc = json.loads((out / rel / "result.json").read_text())
            for f in files:
                state.add_file(f, inputs, reused=True)
            bar.done("reused from the earlier run (same inputs and code)")
            later = False
        else:
            later = early_start and config.figures
            result, _, doc = optimise_case(case, out / rel, method=config.method, with_landscape=config.landscape,
                                           figures=config.figures and not later, progress=bar, previous=prev,
                                           vehicle=vehicle, formats=_formats(config))
            for f in [f"{rel}/result.json"] + [f"{rel}/{f}" for f in doc["figures"]]:
                state.add_file(f, inputs)
        results[case.name] = result
        state.since(f"case {case.name}", t_case)
        # the phases of the cases, summed (set-up including the first compile of the kernels a case needs,
        # landscape, search, figures): where a run's time goes
        _add_case_timings(state, result)
        cases_bar.advance(1, case.name)
        state.doc["cases"][case.name] = _case_entry(result, doc, rel)
        state.doc["cases"] = {n: state.doc["cases"][n] for n in cases if n in state.doc["cases"]}
        _order_figures(state)
        if later:  # (expected outputs from now on, before the summary shows the case)
            figures.add(case.name, result, doc, rel, inputs)
        if early_start:  # the sets whose cases are all done: their full-car runs start now
            full_car.submit([s for s in build_sets(config, results, ready_only=True)
                             if s.name not in full_car.submitted])
        if figures.SEND == "at once":
            figures.send()  # after the runs: an idle worker takes a run first
        figures.poll()
        state.save()
    state.doc["timings_s"]["optimisation"] = time.perf_counter() - t0
    cases_bar.done(f"{len(config.cases)} cases")
    figures.send()
    # 2. suspension sets
    sets = build_sets(config, results)
    state.doc["sets"] = {s.name: s.to_dict() for s in sets}
    state.save()
    # 3. verification and cross-fidelity ride runs on the full car, on the engine's workers; the case
    # figures are drawn here meanwhile
    t0 = time.perf_counter()
    (out / "verification").mkdir(exist_ok=True)
    full_car.submit([s for s in sets if s.name not in full_car.submitted])
    figures.draw_here()
    # the ride runs were sent first: the comparison is made here while the workers still run the
    # verification runs; while this process would wait for runs, it draws case figures no worker has started
    while not full_car.finished(ride=True) and figures.steal_one():
        pass
    full_car.gather(display, ride=True)
    if config.ride and sets:
        t_cf = state.clock()
        _cross_fidelity(config, out, state, display, sets, vehicle, full_car)
        state.since("cross-fidelity comparison", t_cf)
    while not full_car.finished(ride=False) and figures.steal_one():
        pass
    full_car.gather(display, ride=False)
    _order_verification(state, config, sets, names)
    state.doc["outputs"]["mcap"] += [full_car.ride_files[(m, s.name, ls)] for m in config.ride
                                     for ls in full_car.load_states for s in sets]
    state.doc["timings_s"]["verification"] = time.perf_counter() - t0
    state.doc["timings_s"]["full_car_runs_summed"] = full_car.task_seconds()
    for kind, seconds in full_car.run_seconds.items():
        state.doc["timings_s"][f"full_car_{kind}_runs_summed"] = seconds
    state.doc["timings_s"]["full_car_wait"] = full_car.waited
    state.doc["comparison"] = compare_sets(state.doc["verification"])
    state.doc["findings"] = findings(state.doc)
    state.save()
    # 4. recordings, figures, report
    t0 = time.perf_counter()
    t_out = state.clock()
    records = {}
    outputs_inputs = _digest([state.doc["files"].get(_mcap_rel(names, m, s.name), {}).get("sha256")
                              for m in config.manoeuvres for s in sets], code)
    if config.manoeuvres and sets and (config.rrd or config.figures or config.report):
        from pipeline.mcap_io import read_recording

        for m in config.manoeuvres:
            records[m] = {s.name: read_recording(out / _mcap_rel(names, m, s.name)) for s in sets
                          if (out / _mcap_rel(names, m, s.name)).is_file()}
    if config.rrd and records:
        from pipeline.replay import save_replay

        bar = display.bar("rerun recordings", total=len(records))
        for m, runs in records.items():
            rel = f"verification/{names['manoeuvres'][m]}.rrd"
            save_replay(list(runs.values()), out / rel, labels=list(runs))
            state.doc["outputs"]["rrd"].append(rel)
            state.add_file(rel, outputs_inputs)
            bar.advance(1, rel)
        bar.done(f"{len(records)} .rrd files")
        state.save()
    if config.figures and records:
        from pipeline.plots import verification_figures

        bar = display.bar("verification figures")
        files = verification_figures(records, out / "verification", formats=_formats(config), progress=bar.set)
        bar.done(f"{len(files)} files")
        for f in files:
            rel = str(Path(f).relative_to(out))
            state.doc["outputs"]["figures"].append(rel)
            state.add_file(rel, outputs_inputs)
        state.save()
    while figures.steal_one():  # the report shows them
        pass
    t_wait = state.clock()
    figures.gather()
    state.doc["timings_s"]["case_figures_wait"] = state.since("wait for the case figures", t_wait)
    if config.report:
        from pipeline.report import write_report

        state.doc["status"] = "complete"
        write_report(out, state.doc, results)
        state.doc["outputs"]["report"] = "report.html"
        state.add_file("report.html", outputs_inputs)
    state.doc["timings_s"]["outputs"] = time.perf_counter() - t0
    state.since("outputs (recordings, verification figures, report)", t_out)


class _CaseFigures:
    """The inspection figures of the cases whose figures are drawn after the case (early start): as tasks on
    the engine's local workers when it has two or more, else in this process (:meth:`draw_here`, while the
    full car runs or a kernel compiles). A finished case's figure task goes to the workers (``SEND``) while
    the cases run only when no full-car run waits or runs, and no more than ``IDLE_TASKS`` at a time
    (:meth:`send_if_idle`, called as each run or figure task finishes), and every remaining one once the
    cases are done, always at a priority below the full-car runs (a run submitted meanwhile takes a free
    worker first). A case's figures are listed (in its ``result.json`` and the summary) once they are
    written; those added are expected outputs, so an interrupted run lists what it did not write.

    ``config``: the run configuration; ``out``: the output folder; ``state``: the run's summary state;
    ``display``: the progress display; ``full_car``: the job's full-car runs, whose engine takes the
    figures (None: every figure in this process).
    """

    PRIORITY = -1  # Dask priority of a figure task (the full-car runs have 0)
    # When a finished case's figure task goes to the workers: "idle" while the cases run only when no
    # full-car run waits or runs (the workers would idle otherwise), at most IDLE_TASKS at a time; "done"
    # once the cases are done; "at once" as soon as its case is done. Measured under load
    # (docs/performance.md, "The schedule of suspopt run"), workers drawing figures beside the runs took
    # the cores the cases' landscapes use and lengthened the main process's chain, the job's critical
    # path, by more than the figures saved; "idle" uses only the time the workers have no run for.
    SEND = "idle"
    # figure tasks in flight while the cases run (None: one less than the workers that have a core each,
    # at least one, so that the main process keeps a core: its cases are the job's critical path)
    IDLE_TASKS: int | None = None

    def __init__(self, config: RunConfig, out: Path, state: _State, display, full_car: _FullCarRuns | None):
        self.config, self.out, self.state, self.display = config, out, state, display
        engine = full_car.engine if full_car is not None else None
        # a local cluster's workers share this folder and cores; a remote cluster's do not
        self.engine = engine if engine is not None and engine.scheduler is None and engine.workers >= 2 else None
        self.here: list[tuple] = []  # (name, result, result document, folder, inputs digest) to draw here
        self.tasks: list[tuple] = []  # (batch, the same) on the workers, not recorded yet
        self.to_send: list[tuple] = []  # (payload, the same) for the workers, not sent yet (send)
        self.claim = f"{os.getpid()}-{time.time_ns()}"  # this job's claims (pipeline.case_job.claim_figures)
        self.full_car = full_car
        if self.engine is not None:
            from pipeline.engine import cores

            self.idle_tasks = self.IDLE_TASKS or max(1, min(self.engine.workers, cores()) - 1)
        self.cases_done = False  # set by send(): from then on every figure task goes at once

    def add(self, name: str, result: CaseResult, doc: dict, rel: str, inputs: str) -> None:
        """Draw the figures of case ``name`` (its ``result`` and result document ``doc``, in folder ``rel`` of
        the output, made from ``inputs``): on a worker if the engine runs (sent by :meth:`send`), else
        later in this process."""
        from pipeline.plots import case_figure_stems

        formats = _formats(self.config)
        stems = case_figure_stems(name, result.landscape is not None).values()
        self.state.expect(*[f"{rel}/{stem}.{k}" for stem in stems for k in formats])
        item = (name, result, doc, rel, inputs)
        if self.engine is None or not self.engine.started:
            self.here.append(item)
            return
        from pipeline.case_job import figures_payload

        payload = figures_payload(result, self.out / rel, self.config.vehicle or None, formats, self.claim)
        with self.full_car.lock:
            self.to_send.append((payload, item))
        if self.SEND == "idle":
            self.send_if_idle()

    def send(self) -> None:
        """Submit the figure tasks added and not sent yet to the workers (the cases are done)."""
        from pipeline.case_job import figures_task

        if self.engine is None:
            return
        with self.full_car.lock:
            self.cases_done = True
            if self.full_car.closing:
                return
            for payload, item in self.to_send:
                self.tasks.append((self.engine.submit(figures_task, [payload], priority=self.PRIORITY), item))
            self.to_send.clear()

    def send_if_idle(self) -> None:
        """While the cases run (``SEND`` "idle"): submit the first figure task not sent yet if no full-car
        run waits or runs and fewer than ``IDLE_TASKS`` figure tasks are in flight. Called in this process
        when a case is done and in a thread of the Dask client as each run or figure task finishes."""
        from pipeline.case_job import figures_task

        if self.engine is None or self.SEND != "idle":
            return
        with self.full_car.lock:
            if self.cases_done or self.full_car.closing or not self.to_send:
                return
            if sum(not batch.finished for batch, _ in self.tasks) >= self.idle_tasks or self.full_car.busy():
                return
            payload, item = self.to_send[0]
            batch = self.engine.submit(figures_task, [payload], priority=self.PRIORITY)
            del self.to_send[0]  # (only once sent: a failed submit leaves it to send())
            self.tasks.append((batch, item))
        batch.add_done_callback(self.send_if_idle)

    def steal_one(self) -> bool:
        """Draw here the figures of the first case whose figures no worker has started (this process would
        wait otherwise); False when there is none (every figure task is drawn or being drawn)."""
        from pipeline.case_job import claim_figures

        self.poll()
        for batch, item in self._sent():
            if claim_figures(self.out / item[3], self.claim):
                batch.cancel()
                with self.full_car.lock:
                    self.tasks.remove((batch, item))
                self._draw(item)
                return True
        return False

    def _sent(self) -> list[tuple]:
        """The figure tasks sent and not recorded yet (a copy: send_if_idle adds to them from another
        thread)."""
        if self.full_car is None:
            return list(self.tasks)
        with self.full_car.lock:
            return list(self.tasks)

    def poll(self) -> None:
        """Record the figures the workers have written since the last call (without waiting)."""
        for batch, item in self._sent():
            batch.poll(lambda i, res, item=item, batch=batch: self._record(item, res, batch.timings.get(i)))
            if batch.done:
                with self.full_car.lock:
                    self.tasks.remove((batch, item))

    def gather(self) -> None:
        """Wait for the figures still drawn on the workers and record them."""
        self.send()
        for batch, item in self._sent():
            batch.gather(lambda i, res, item=item, batch=batch: self._record(item, res, batch.timings.get(i)))
        self.tasks = []

    def _record(self, item: tuple, res, timing=None) -> None:
        from pipeline.case_job import list_figures
        from pipeline.engine import TaskFailure

        name, result, doc, rel, inputs = item
        if isinstance(res, TaskFailure) or res.get("claimed_elsewhere"):
            # the worker could not draw them (it died, or a retry found its own claim): drawn here instead
            self._draw(item)
            return
        self.state.task_event(f"figures {name}", timing)
        result.timings["figures"] = res["seconds"]
        list_figures(result, self.out / rel, doc, res["files"])
        _record_case_figures(self.state, name, result, rel, inputs, res["files"])

    def _draw(self, item: tuple) -> None:
        """Draw and record the figures of the case ``item`` in this process."""
        from pipeline.case_job import write_case_figures

        name, result, doc, rel, inputs = item
        mark = self.state.clock()
        files = write_case_figures(result, self.out / rel, doc, formats=_formats(self.config))
        self.state.since(f"figures {name}", mark)
        _record_case_figures(self.state, name, result, rel, inputs, files)

    def draw_here(self) -> None:
        """Draw the figures of the cases waiting for this process, and record them."""
        if not self.here:
            return
        fig_bar = self.display.bar("case figures", total=len(self.here))
        for item in self.here:
            self._draw(item)
            fig_bar.advance(1, item[0])
        fig_bar.done(f"{len(self.here)} cases")
        self.here.clear()


def _record_case_figures(state: _State, name: str, result: CaseResult, rel: str, inputs: str, files) -> None:
    """Record in the summary the figures ``files`` of case ``name`` (its ``result``, in folder ``rel``, made
    from ``inputs``) and its rewritten result.json."""
    for f in [f"{rel}/result.json"] + [f"{rel}/{Path(f).name}" for f in files]:
        state.add_file(f, inputs)
    state.doc["timings_s"]["cases_figures"] = (state.doc["timings_s"].get("cases_figures", 0.0)
                                               + result.timings.get("figures", 0.0))
    state.doc["cases"][name]["figures"] = [f"{rel}/{Path(f).name}" for f in files]
    _order_figures(state)
    state.save()


def _order_figures(state: _State) -> None:
    """List the cases' figures first, in the configured order of the cases (whatever order they were drawn
    in), then the other figures in the order they were written."""
    figures = state.doc["outputs"]["figures"]
    state.doc["outputs"]["figures"] = [f for c in state.doc["cases"].values() for f in c["figures"]] \
        + [f for f in figures if not f.startswith("cases/")]


def _formats(config: RunConfig) -> tuple[str, ...]:
    """The figures' file formats: PNG, and SVG beside it when ``config.svg`` asks for it."""
    return ("png", "svg") if config.svg else ("png",)


def _add_case_timings(state: _State, result: CaseResult) -> None:
    """Add a case's phase times [s] (set-up including the first compile of the kernels it needs, landscape,
    search, figures) to the job's sums in timings_s: where a run's time goes."""
    for phase in ("setup", "landscape", "optimisation", "figures"):
        key = f"cases_{'search' if phase == 'optimisation' else phase}"
        timings = state.doc["timings_s"]
        timings[key] = timings.get(key, 0.0) + result.timings.get(phase, 0.0)


class _FullCarRuns:
    """The full-car runs of a job on the engine (pipeline.engine): the verification runs (manoeuvre x set)
    and the cross-fidelity ride runs (ride x load state x set), submitted as soon as their set is known,
    each reused instead when the earlier run in the folder recorded it from the same inputs and code.
    A local cluster of ``config.workers`` processes (one worker, or a single run: in this process), or the
    cluster at ``config.scheduler``."""

    # Dask priority of the ride runs: the comparison the main process makes right after the cases needs
    # them all, the verification runs only come after it (and the case figures, at -1, at the end)
    RIDE_PRIORITY = 1
    # the workers' OS niceness: 10 measured 4 % faster than main under a moderate load, but under a heavy
    # one the other processes of the machine starved the workers (a cold job 399 s against main's 250 s)
    WORKER_NICE = 0

    def __init__(self, config: RunConfig, out: Path, state: _State, vehicle, vehicle_digest: str, code: str):
        from pipeline.engine import Engine

        self.config, self.out, self.state, self.code, self.vdigest = config, out, state, code, vehicle_digest
        self.load_states = list(vehicle.load_states) or [vehicle.load_state]
        planned = len(config.sets) * (len(config.manoeuvres) + len(config.ride) * len(self.load_states))
        local = 0 if config.workers <= 1 or planned <= 1 else min(config.workers, planned)
        self.engine = Engine(scheduler=config.scheduler or None, workers=local,
                             warm="pipeline.series:warm" if local else None, nice=self.WORKER_NICE)
        self.submitted: set[str] = set()
        self.batches: list[tuple[list[dict], object]] = []
        self.ride_files: dict[tuple[str, str, str], str] = {}
        # (ride, set, load state) -> what the comparison reads of a ride run its worker made
        # (pipeline.series.ride_essentials); a run reused from the earlier run in the folder is read back
        self.ride_records: dict[tuple[str, str, str], object] = {}
        self.bar = None  # the progress row of the runs, while some are to gather
        self.gathered = 0
        self.waited = 0.0  # s, this process's time waiting for the runs
        self.run_seconds: dict[str, float] = {}  # s, the runs' own wall times in their workers, by kind
        self.on_record = None  # called after each run is recorded (e.g. to record figures drawn meanwhile)
        self._on_done: list = []  # called (in a thread of the Dask client) as each run finishes
        # guards what the job's threads share: the figure tasks (_CaseFigures), ``closing``
        self.lock = threading.Lock()
        self.closing = False  # the engine is closing: nothing more is sent to it

    def inputs(self, task: dict) -> str:
        """The digest of what a run ``task`` depends on (all but its output path and the vehicle file's
        name: the vehicle enters by its content digest) with the code's."""
        return _digest({k: v for k, v in task.items() if k not in ("mcap", "vehicle")}, self.vdigest, self.code)

    def ride_rel(self, ride: str, set_name: str, load_state: str) -> str:
        return f"verification/{file_stem(ride)}__{file_stem(set_name)}__{file_stem(load_state)}.mcap"

    def submit(self, sets, start: bool = False) -> None:
        """Send the runs of ``sets`` that the earlier run in the folder cannot give (see the class) to the
        engine, which starts in the background if it has not yet (its workers warm up while this process
        goes on); ``start``: start it even if there is no run to send now."""
        config, state, names = self.config, self.state, self.state.names
        tasks, rides = [], []
        base = {"vehicle": config.vehicle, "dt": config.dt, "shorten": config.shorten}
        for m in config.manoeuvres:
            for s in sets:
                rel = _mcap_rel(names, m, s.name)
                task = {"manoeuvre": m, "set": s.to_dict(), **base, "seed": config.seed,
                        "load_state": config.load_state, "mcap": str(self.out / rel)}
                task["inputs"] = self.inputs(task)
                old = state.previous.get("verification", {}).get(m, {}).get(s.name)
                if old is not None and not old.get("failed") and state.reusable(rel, task["inputs"]):
                    state.doc["verification"].setdefault(m, {})[s.name] = old
                    state.add_file(rel, task["inputs"], reused=True)
                else:
                    tasks.append(task)
        for m in config.ride:
            for ls in self.load_states:
                for s in sets:
                    rel = self.ride_rel(m, s.name, ls)
                    self.ride_files[(m, s.name, ls)] = rel
                    # the run compare_ride would make: the ride's own seed, this load state
                    task = {"manoeuvre": m, "set": s.to_dict(), **base, "seed": None, "load_state": ls,
                            "mcap": str(self.out / rel), "ride": True}
                    task["inputs"] = self.inputs(task)
                    if state.reusable(rel, task["inputs"]):
                        state.add_file(rel, task["inputs"], reused=True)
                    else:
                        rides.append(task)
        self.submitted |= {s.name for s in sets}
        if sets:
            now = time.time()
            state.event(f"submit the runs of {', '.join(repr(s.name) for s in sets)}", "main", now, now)
        if (tasks or rides or start) and (config.manoeuvres or config.ride):
            self.engine.start_in_background()
        (self.out / "verification").mkdir(exist_ok=True)
        for batch, priority in ((rides, self.RIDE_PRIORITY), (tasks, 0)):
            if batch:
                self.batches.append((batch, self.engine.submit(_verify_task, batch, priority=priority)))
                for fn in self._on_done:
                    self.batches[-1][1].add_done_callback(fn)
        state.save()

    def on_run_done(self, fn) -> None:
        """Call ``fn()`` each time one of the runs submitted so far or later finishes, in a thread of the Dask
        client (:meth:`pipeline.engine.Batch.add_done_callback`).

        ``fn``: the function to call (quick, not raising).
        """
        self._on_done.append(fn)
        for _, batch in list(self.batches):
            batch.add_done_callback(fn)

    def busy(self) -> bool:
        """Whether a submitted run waits or runs (has not finished), from any thread."""
        return not all(batch.finished for _, batch in list(self.batches))

    def finished(self, ride: bool) -> bool:
        """Whether every submitted ride run (``ride``) or verification run has finished (without waiting)."""
        return all(batch.finished for tasks, batch in self.batches if bool(tasks[0].get("ride")) == ride)

    def gather(self, display, ride: bool) -> None:
        """Wait for the submitted ride runs (``ride``) or verification runs and record each in the summary
        as it comes (``display``: the progress display)."""
        if self.bar is None and self.batches:
            self.bar = display.bar("full-car runs", total=sum(len(t) for t, _ in self.batches))
        t0 = time.perf_counter()
        mark = self.state.clock()
        todo = [b for b in self.batches if bool(b[0][0].get("ride")) == ride]
        self.batches = [b for b in self.batches if bool(b[0][0].get("ride")) != ride]
        for tasks, batch in todo:
            batch.gather(on_result=lambda i, res, tasks=tasks, batch=batch: self._record(tasks[i], res, self.bar,
                                                                                        batch.timings.get(i)))
            self.gathered += len(tasks)
        self.waited += time.perf_counter() - t0
        if todo:
            self.state.since(f"wait for the {'ride' if ride else 'verification'} runs", mark)
        if self.bar is not None and not self.batches:
            self.bar.done(f"{self.gathered} full-car runs")
            self.bar = None

    def _record(self, task: dict, res, bar, timing=None) -> None:
        from pipeline.engine import TaskFailure

        state, out = self.state, self.out
        state.task_event(f"{'ride' if task.get('ride') else 'run'} {task['manoeuvre']}, {task['set']['name']}"
                         + (f", {task['load_state']}" if task.get("ride") else ""), timing)
        if isinstance(res, TaskFailure):  # the worker died under the run
            res = {"manoeuvre": task["manoeuvre"], "set": task["set"]["name"], "mcap": task["mcap"],
                   "inputs": task["inputs"], "summary": {"completed": False, "failed": True, "error": str(res)},
                   "wall_time_s": 0.0, "simulated_s": 0.0}
        rel = str(Path(res["mcap"]).relative_to(out))
        kind = "ride" if task.get("ride") else "verification"
        self.run_seconds[kind] = self.run_seconds.get(kind, 0.0) + float(res["wall_time_s"])
        if task.get("ride"):
            if res["summary"].get("failed"):  # as compare_ride would: the comparison needs every run
                raise RuntimeError(f"the ride run of {res['set']!r} ({task['load_state']}) did not complete: "
                                   f"{res['summary'].get('error')}")
            state.add_file(rel, res["inputs"])
            state.save()
            if res.get("ride") is not None:
                self.ride_records[(task["manoeuvre"], res["set"], task["load_state"])] = res["ride"]
            bar.advance(1, f"{res['manoeuvre']}, {res['set']}, {task['load_state']}")
            if self.on_record is not None:
                self.on_record()
            return
        entry = dict(res["summary"])
        entry["mcap"] = rel
        entry["wall_time_s"] = res["wall_time_s"]
        entry["simulated_s"] = res["simulated_s"]
        state.doc["verification"].setdefault(res["manoeuvre"], {})[res["set"]] = entry
        if entry.get("failed"):
            state.doc["failed_runs"].append({"manoeuvre": res["manoeuvre"], "set": res["set"],
                                             "error": entry["error"]})
        if (out / entry["mcap"]).is_file():
            state.add_file(entry["mcap"], res["inputs"])
        state.save()
        bar.advance(1, f"{res['manoeuvre']}, {res['set']}: peak roll "
                       f"{math.degrees(res['summary'].get('peak_roll', float('nan'))):.2f} deg")
        if self.on_record is not None:
            self.on_record()

    def task_seconds(self) -> float:
        """The full-car runs' own times summed [s] (each in its worker): the work the engine did."""
        return float(sum(t.duration for t in self.engine.timings))

    def close(self) -> None:
        with self.lock:
            self.closing = True
        self.engine.close()


def _cross_fidelity(config: RunConfig, out: Path, state: _State, display, sets, vehicle, runs: _FullCarRuns) -> None:
    """The cross-fidelity ride comparison (fullcar_bullet.ride_compare) of every set in every load state,
    from the full-car runs made on the engine (each recorded to
    verification/<ride>__<set>__<load state>.mcap): what the comparison reads of each run comes from its
    worker, or for a run reused from the earlier run in the folder from its recording (the same data bit
    for bit: pipeline.series.ride_essentials); the blocks go to summary.json's ``cross_fidelity``, their
    figures beside the recordings."""
    from fullcar_bullet.ride_compare import RIDE_SIGNALS, compare_ride
    from pipeline.mcap_io import read_recording
    from pipeline.series import ride_essentials

    t0 = time.perf_counter()
    doc = state.doc.setdefault("cross_fidelity", {})
    bar = display.bar("cross-fidelity ride", total=len(config.ride))
    for m in config.ride:
        rels = {(s.name, ls): runs.ride_files[(m, s.name, ls)] for ls in runs.load_states for s in sets}
        records = {}
        for key, rel in rels.items():
            records[key] = runs.ride_records.pop((m, *key), None)
            if records[key] is None:
                records[key] = ride_essentials(read_recording(out / rel, signals=RIDE_SIGNALS))
        block = compare_ride(sets, vehicle, m, dt=config.dt, shorten=config.shorten if config.shorten < 1.0 else None,
                             records=records, load_states=runs.load_states)
        if config.figures:
            from pipeline.plots import cross_fidelity_figures

            files = cross_fidelity_figures(block, out / "verification", file_stem(m))
            block["figures"] = [str(Path(f).relative_to(out)) for f in files]
            for rel in block["figures"]:
                state.doc["outputs"]["figures"].append(rel)
                state.add_file(rel, _digest(m, [state.doc["files"][r]["sha256"] for r in rels.values()], runs.code))
        doc[m] = block
        state.freeze("cross_fidelity", m)
        bar.advance(1, m)
        state.save()
    bar.done(f"{len(config.ride)} ride comparison(s)")
    state.doc["timings_s"]["cross_fidelity"] = time.perf_counter() - t0


def _order_verification(state: _State, config: RunConfig, sets, names) -> None:
    """Parallel runs finish in any order: list them in the configured order (manoeuvres, then sets)."""
    ver = state.doc["verification"]
    order = [(m, s.name) for m in config.manoeuvres for s in sets]
    state.doc["verification"] = {m: {s: ver[m][s] for mm, s in order if mm == m and s in ver.get(m, {})}
                                 for m in dict.fromkeys(mm for mm, _ in order) if m in ver}
    state.doc["outputs"]["mcap"] = [_mcap_rel(names, m, s) for m, s in order
                                    if s in state.doc["verification"].get(m, {})]
    state.save()


EQUAL_LEVEL = "initial, linearised"  # the initial set's linear equivalents (lumped.vehicle.linearisation)


def compare_sets(verification: dict) -> dict:
    """Per manoeuvre: each compared metric of each set, relative to "linear optimum" and "initial"
    (ratio - 1; negative means smaller roll), when those sets are present; and "initial" relative to
    "initial, linearised" (the same damping level on the road: the effect of the curve shape alone).
    A speed series (the fishhook) is compared on the segments both sets passed
    (:func:`fullcar_bullet.sampling.common_segment_metrics`), listed in ``segments_compared``.

    ``verification``: {manoeuvre: {set name: run summary}} as in summary.json."""
    from fullcar_bullet.sampling import common_segment_metrics, passed_segments

    out = {}
    for m, runs in verification.items():
        cmp = {}
        for base in ("initial", "linear optimum", EQUAL_LEVEL):
            if base not in runs:
                continue
            for name, r in runs.items():
                if name == base or (base == EQUAL_LEVEL and name != "initial") or (name == EQUAL_LEVEL):
                    continue
                key = f"{name} vs {base}"
                if r.get("failed") or runs[base].get("failed"):
                    cmp[key] = {"failed": True}
                    continue
                a, b, extra = r, runs[base], {}
                if passed_segments(a) is not None and passed_segments(b) is not None:
                    # a speed series (the fishhook): the runs both sets passed, at the same speeds
                    a, b, common = common_segment_metrics(a, b)
                    extra = {"segments_compared": [list(c) for c in common]}
                    if not common:
                        cmp[key] = {"no_common_segment": True, **extra}
                        continue
                cmp[key] = {**{k: (a[k] / b[k] - 1.0) if b.get(k) else None
                               for k in COMPARED if k in a and k in b}, **extra}
        out[m] = cmp
    return out


def findings(doc: dict) -> list[str]:
    """Plain statements of what the run shows against the paper's claims (the paper: the nonlinear optimum
    rolls less than the linear one and than the initial set in the double lane change, Fig. 36-39; for
    case 6 comfort 9.95 % worse and handling 2.19 % better).

    ``doc``: the summary document of a run.
    """
    out = []
    for m, cmp in doc.get("comparison", {}).items():
        for key, paper in (("nonlinear optimum vs linear optimum", "Fig. 38-39"),
                           ("nonlinear optimum vs initial", "Fig. 36-37"),
                           (f"initial vs {EQUAL_LEVEL}", "Fig. 38-39 at equal damping level: the shape alone")):
            if key not in cmp:
                continue
            vals = cmp[key]
            if vals.get("failed"):
                out.append(f"{m}: {key}: not compared, a run failed (see failed_runs)")
                continue
            if vals.get("no_common_segment"):
                out.append(f"{m}: {key}: not compared, the two sets pass no run at the same speed")
                continue
            on = ""
            if vals.get("segments_compared"):
                on = f" (on the {len(vals['segments_compared'])} runs both sets passed)"
            parts = [f"{k.replace('_', ' ')} {100 * v:+.1f} %" for k, v in vals.items()
                     if v is not None and k in ("peak_roll", "rms_roll", "peak_roll_rate", "rms_roll_rate")]
            roll_keys = [k for k in ("peak_roll", "rms_roll", "peak_roll_rate", "rms_roll_rate")
                         if vals.get(k) is not None]
            less = [k for k in roll_keys if vals[k] < 0.0]
            verdict = ("agrees with the paper (less roll)" if len(less) == len(roll_keys) else
                       "disagrees with the paper (more roll)" if not less else
                       f"agrees only in part ({', '.join(less)} lower)")
            out.append(f"{m}: {key}{on}: {', '.join(parts)} -> {verdict}, paper {paper}")
    for name, c in doc.get("cases", {}).items():
        cc = c.get("comparison")
        if cc:
            out.append(f"{name}: comfort {cc['comfort_change_percent']:+.2f} %, handling "
                       f"{cc['handling_change_percent']:+.2f} % against the previous optimum on the same road "
                       "(paper: +9.95 %, -2.19 %)")
    return out
