"""Run an optimisation case and write its outputs: ``result.json`` and the inspection figures.

``optimise_case("qc_linear_random", out_dir)`` is what ``suspopt optimise`` calls; notebooks can call it
too. ``result.json`` holds the case definition, the optimum, every iteration (design variables,
objective, each term), the start and optimum metrics, timings and the software version.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from lumped.provenance import software_version
from lumped.study.cases import CaseResult, Landscape, load_case, run_case
from pipeline.outputs import write_json
from pipeline.plain import jsonable

RESULT_SCHEMA = "suspopt.case-result/1"


def landscape_summary(land: Landscape) -> dict:
    """The landscape as plain data; failed (diverged or unstable) points are null in ``value`` and
    counted in ``failed_points``, with the first reason in ``failure``.

    ``land``: the landscape of a case result.
    """
    grid_min = None
    if np.isfinite(land.value).any():
        i = int(np.nanargmin(land.value))
        iy, ix = divmod(i, land.x.size)
        grid_min = {land.variables[0]: float(land.x[ix]), land.variables[1]: float(land.y[iy]),
                    "value": float(land.value[iy, ix]), "resolution": land.resolution}
    return {"variables": list(land.variables), "n": int(land.x.size), "x": land.x, "y": land.y,
            "centre": land.centre, "grid_minimum": grid_min, "failed_points": land.failed,
            "failure": land.failure, "wall_time_s": land.wall_time, "value": land.value}


def result_document(result: CaseResult, land: Landscape | None = None, figures=()) -> dict:
    """The ``result.json`` document of a case: the result's plain data, the software version, the landscape
    summary and the figures' file names.

    ``result``: the case result; ``land``: its landscape, or None; ``figures``: paths of the figures written for
    it.
    """
    doc = {"schema": RESULT_SCHEMA, "software_version": software_version(), **result.to_dict()}
    if land is not None:
        doc["landscape"] = landscape_summary(land)
    doc["figures"] = [str(Path(f).name) for f in figures]
    return jsonable(doc)


def optimise_case(case, out_dir: str | Path | None = None, method: str | None = None, with_landscape: bool = True,
                  figures: bool = True, progress=None, previous: CaseResult | None = None,
                  vehicle=None, global_stage: str | None = None,
                  formats: tuple[str, ...] = ("png",)) -> tuple[CaseResult, Landscape | None, dict]:
    """Optimise ``case`` (a preset name, a path or a Case) and, if ``out_dir`` is given, write
    ``result.json`` and the figures there. Returns (result, landscape or None, the result document).

    ``progress`` is a :class:`pipeline.progress.Bar` (or None): its note follows the global stage and the
    iterations, and rows of its display count the landscape's designs and the figures; ``global_stage``
    overrides the case's ("grid" | "none"). A failed optimisation (a diverged simulation) is written with
    ``"success": false`` and its message, and reported, not hidden.

    ``method``: the optimiser, overriding the case's (None: the case's); ``with_landscape``: compute the
    objective landscape over the first two variables (and its figure); ``figures``: write the figures;
    ``previous``: the result of the case named in ``case.previous`` (run first when None); ``vehicle``: the
    vehicle (None: the shipped one); ``formats``: the figures' file formats (PNG only by default).
    """
    case = load_case(case) if isinstance(case, (str, Path)) else case
    if vehicle is None:
        from lumped.vehicle.description import load_vehicle

        vehicle = load_vehicle()

    def on_iteration(it):
        if progress is not None:
            xs = ", ".join(f"{v:.4f}" for v in it.x)
            progress.update(f"iteration {it.k:3d}  objective {it.value:.5f}  x = [{xs}]  ({it.n_evaluations} runs)")

    def on_stage(line):
        if progress is not None:
            progress.update(line, force=True)

    t0 = time.perf_counter()
    n = case.landscape.get("n", 40) if with_landscape and len(case.design) >= 2 else None
    row = None if progress is None or n is None else progress.child(f"  {case.name}: landscape {n} x {n}",
                                                                       total=n * n)
    result = run_case(case, vehicle=vehicle, previous=previous, progress=on_iteration, method=method,
                      landscape_n=n, global_stage=global_stage, stage_progress=on_stage,
                      landscape_progress=None if row is None else row.set)
    land = result.landscape
    if row is not None:
        row.done(f"{land.failed} failed points")
    files: list[Path] = []
    if out_dir is not None:
        Path(out_dir).mkdir(parents=True, exist_ok=True)
        if figures:
            files = _draw_figures(result, out_dir, formats, progress)
        result.timings["with_outputs"] = time.perf_counter() - t0
    doc = result_document(result, land, files)
    doc["vehicle"] = {"name": vehicle.name, "source_file": vehicle.source_file}
    if out_dir is not None:
        write_json(Path(out_dir) / "result.json", doc)
    if progress is not None:
        o = result.optimisation
        state = "converged" if o.success else f"NOT converged: {o.message}"
        progress.done(f"{state}; {len(o.runs)} local runs, {len(o.evaluations)} simulations; "
                      f"objective {o.value:.5f}")
    return result, land, doc


def write_case_figures(result: CaseResult, out_dir: str | Path, doc: dict, formats: tuple[str, ...] = ("png",),
                       progress=None) -> list[Path]:
    """Write the inspection figures of a case into ``out_dir`` and (re)write its ``result.json`` with them
    listed: what :func:`optimise_case` does after the search, callable later so that a job can draw the
    figures while other work runs. Returns the figures' paths; the time taken goes to
    ``result.timings["figures"]`` [s].

    ``result``: the case result (with its landscape, if any); ``out_dir``: the case's folder; ``doc``: its
    result document (:func:`result_document`), updated in place; ``formats``: the figures' file formats;
    ``progress``: a :class:`pipeline.progress.Bar` whose child row counts the figures (or None).
    """
    files = _draw_figures(result, out_dir, formats, progress)
    list_figures(result, out_dir, doc, files)
    return files


def list_figures(result: CaseResult, out_dir: str | Path, doc: dict, files) -> None:
    """(Re)write a case's ``result.json`` with its figures ``files`` (written, wherever they were drawn)
    listed, and its timings.

    ``result``: the case result; ``out_dir``: the case's folder; ``doc``: its result document, updated in
    place; ``files``: the figures' paths or file names.
    """
    doc["figures"] = [str(Path(f).name) for f in files]
    doc["timings_s"] = jsonable(dict(result.timings))
    write_json(Path(out_dir) / "result.json", doc)


CLAIM_SUFFIX = ".figures-claim"  # the file that says who draws a case's figures (claim_figures)


def figures_payload(result: CaseResult, out_dir: str | Path, vehicle: str | None, formats: tuple[str, ...],
                    claim: str | None = None) -> dict:
    """What :func:`figures_task` needs to draw the figures of ``result`` in another process: the result
    without its live simulation objects (the problem and the two responses, rebuilt there from the case
    and the vehicle: smaller to send, and the same bits) and without its objective's reference response
    (no figure draws it), where to write, and where this process's numba kernels are cached (the other
    process loads them from there instead of compiling them again).

    ``result``: the case result; ``out_dir``: the case's folder; ``vehicle``: the vehicle file the result was
    made with (None: the shipped vehicle); ``formats``: the figures' file formats; ``claim``: the name of
    the claim (:func:`claim_figures`) the task must win before it draws (None: it draws at once).
    """
    from numba.core import config

    # the objective's reference response (a case with a reference suspension: 5 MB) is not drawn
    context = None if result.context is None else replace(result.context, reference=None)
    lean = replace(result, problem=None, start_response=None, optimum_response=None, context=context)
    return {"result": lean, "out_dir": str(out_dir), "vehicle": vehicle, "formats": tuple(formats),
            "numba_cache": config.CACHE_DIR or "", "claim": claim}


def claim_figures(out_dir: str | Path, claim: str) -> bool:
    """Claim the drawing of a case's figures: True for the first process (of those sharing the folder) that
    asks, False for any later one. The job's main process and a worker may both reach a case whose
    figures a worker has not started yet; the claim makes exactly one of them draw.

    ``out_dir``: the case's folder; ``claim``: the claim's name, unique to the job.
    """
    import os

    Path(out_dir).mkdir(parents=True, exist_ok=True)
    try:
        os.close(os.open(Path(out_dir) / f".{claim}{CLAIM_SUFFIX}", os.O_CREAT | os.O_EXCL | os.O_WRONLY))
    except FileExistsError:
        return False
    return True


def figures_task(task: dict) -> dict:
    """Draw the inspection figures of a case in an engine worker (:func:`figures_payload`): the case's
    problem is rebuilt from the case and the vehicle, and the start and optimum responses simulated again
    as :func:`lumped.study.cases.run_case` made them, so the figures are the ones the calling process would
    draw. Returns the figures' file names and the time they took [s] (``result.json`` is the caller's to
    write), or ``{"claimed_elsewhere": True}`` when another process won the task's claim.

    ``task``: the payload.
    """
    from lumped.study.cases import Problem
    from pipeline.engine import load_callers_kernels

    if task.get("claim") and not claim_figures(task["out_dir"], task["claim"]):
        return {"claimed_elsewhere": True}
    load_callers_kernels(task["numba_cache"])
    result = task["result"]
    problem = Problem(result.case, _vehicle(task["vehicle"]))
    result = replace(result, problem=problem, start_response=problem.simulate(result.start),
                     optimum_response=problem.simulate(result.x))
    files = _draw_figures(result, task["out_dir"], tuple(task["formats"]), None)
    return {"files": [str(Path(f).name) for f in files], "seconds": result.timings["figures"]}


@functools.lru_cache(maxsize=4)
def _vehicle(path: str | None):
    """The vehicle of file ``path`` (None: the shipped one), loaded once per process."""
    from lumped.vehicle.description import load_vehicle

    return load_vehicle(path or None)


def _draw_figures(result: CaseResult, out_dir, formats, progress) -> list[Path]:
    from pipeline.plots import case_figures

    row = None if progress is None else progress.child(f"  {result.case.name}: figures")
    t_fig = time.perf_counter()
    files = case_figures(result, out_dir, landscape=result.landscape, formats=formats,
                         progress=None if row is None else row.set)
    result.timings["figures"] = time.perf_counter() - t_fig
    if row is not None:
        row.done(f"{len(files)} files")
    return files


def summary_lines(result: CaseResult, land: Landscape | None = None) -> list[str]:
    """A readable summary of a case result (what ``suspopt optimise`` prints).

    ``result``: the case result; ``land``: its landscape, or None.
    """
    c, o = result.case, result.optimisation
    lines = [f"{c.name}: {c.title}", f"  paper: {c.paper}",
             f"  {o.method}: {'converged' if o.success else 'NOT converged'} ({o.message}); "
             f"{len(o.evaluations)} designs evaluated ({o.n_global_evaluations} in the global stage), "
             f"{o.wall_time:.2f} s"]
    lines += local_optima_lines(result)
    lines.append(f"  {'design variable':22s} {'start':>9s} {'optimum':>9s}")
    for name, a, b in zip(c.design.names, result.start, o.x):
        lines.append(f"  {name:22s} {a:9.4f} {b:9.4f}")
    lines.append(f"  {'objective term':30s} {'weight':>7s} {'start':>12s} {'optimum':>12s}")
    start_obj = result.objective.combine(result.start_terms) if result.objective else float("nan")
    for t in c.terms:
        lines.append(f"  {t.name:30s} {t.weight:7.3g} {result.start_terms[t.name]:12.5g} {o.terms[t.name]:12.5g}")
    lines.append(f"  {'objective':30s} {'':7s} {start_obj:12.5g} {o.value:12.5g}")
    m0, m1 = result.start_metrics, result.optimum_metrics
    lines.append(f"  Wk-weighted body acceleration {m0.a_w:.4f} -> {m1.a_w:.4f} m/s^2 "
                 f"({100 * (m1.a_w / m0.a_w - 1):+.2f} %)")
    lines.append(f"  tyre force change             {m0.tyre_force_change:.1f} -> {m1.tyre_force_change:.1f} N "
                 f"({100 * (m1.tyre_force_change / m0.tyre_force_change - 1):+.2f} %)")
    if m0.roll_rms is not None:
        lines.append(f"  r.m.s. roll                   {math.degrees(m0.roll_rms):.4f} -> "
                     f"{math.degrees(m1.roll_rms):.4f} deg ({100 * (m1.roll_rms / m0.roll_rms - 1):+.2f} %)")
    if result.comparison:
        cc = result.comparison
        worse = lambda v: "worse" if v > 0 else "better"  # noqa: E731
        lines.append(f"  against the previous optimum ({c.previous}) on this road: comfort changed by "
                     f"{abs(cc['comfort_change_percent']):.2f} % ({worse(cc['comfort_change_percent'])}), handling by "
                     f"{abs(cc['handling_change_percent']):.2f} % ({worse(cc['handling_change_percent'])})"
                     + (f", roll by {abs(100 * cc['roll_change']):.2f} % ({worse(cc['roll_change'])})"
                        if "roll_change" in cc else "")
                     + "  [paper: comfort 9.95 % worse, handling 2.19 % better]")
    if land is not None:
        s = landscape_summary(land)["grid_minimum"]
        v0, v1 = land.variables
        failed = f"{land.failed} failed points" + (f": {land.failure}" if land.failed else "")
        if s is None:
            lines.append(f"  landscape {land.x.size}x{land.y.size}: every point failed ({failed})")
        else:
            lines.append(f"  landscape {land.x.size}x{land.y.size}: grid minimum {s['value']:.5g} at {v0} = "
                         f"{s[v0]:.3f}, {v1} = {s[v1]:.3f} ({land.wall_time:.2f} s, {failed})")
    return lines


def local_optima_lines(result: CaseResult) -> list[str]:
    """The global stage and every local run of a result, one line each."""
    o, names = result.optimisation, result.case.design.names
    g = o.global_stage
    lines = []
    if g is not None and g.kind != "none":
        best = ", ".join(f"{v:.3f}" for v in g.best_x) if g.best_x is not None else "-"
        lines.append(f"  global stage: {g.n_points} designs ({g.kind}), {g.n_failed} failed; best "
                     f"{g.best_value:.5g} at ({best})")
    win = next((r for r in o.runs if r.x == tuple(o.x)), None)
    for r in o.runs:
        a = ", ".join(f"{v:.3f}" for v in r.start)
        b = ", ".join(f"{v:.3f}" for v in r.x)
        mark = "*" if r is win else " "
        lines.append(f"  {mark} local optimum from the {r.origin} point ({a}) -> ({b}): {r.value:.5g}, "
                     f"{len(r.iterations) - 1} iterations, {r.n_evaluations} simulations, "
                     f"{'converged' if r.success else 'not converged: ' + r.message}")
    if o.gap > 0.0:
        lines.append(f"  the returned optimum is NOT the best design evaluated: {o.gap:.4g} above it")
    lines.append(f"  ({', '.join(names)}; * = returned)")
    return lines
