"""Design sweeps on the lumped models (``suspopt sweep``): a case's design variables on a grid or a
Sobol / Latin-hypercube sample, over operating points (load states, ISO 8608 road classes, speeds).

A sweep file (``suspopt.sweep/1``, strictly validated by :class:`SweepFile`; JSON Schema
``pipeline/data/schemas/sweep.schema.json``) names the case whose model, road, objective and characteristic
variants are swept, the design variables with their ranges (default: the case's own), the sampling, the
operating points, and the engine settings. Every design at every operating point gets the case's objective
(normalised by the case's start design at that operating point, as the optimiser sees it), the raw value of
every objective term and the ride metrics (:mod:`lumped.evaluation.ride_metrics`); a run that diverges or is
implausible gets status "failed" and its reason, never a silent NaN.

The work is cut into batches of designs at one operating point, about a second of work each (one
:mod:`pipeline.engine` task, simulated through the batch kernels a few dozen designs at a time so that
memory stays bounded). Each finished batch is written at once as its own Parquet part
(``parts/part-NNNNNN.parquet``, atomically) and entered in ``manifest.json`` with its digest; ``resume=True``
keeps every part whose inputs match and runs only the missing batches. At the end the parts are joined in
batch order into ``sweep.parquet`` (one row per design and operating point, ordered by ``point``), the
summary figures are drawn and ``summary.json`` lists the files with their digests.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import time
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import Field

from lumped.errors import DataFileError, SimulationError, read_toml
from lumped.excitation.iso8608 import ISO8608_CLASSES
from lumped.schema import NonEmptyStr, StrictModel, integer, number, unset, validate
from lumped.study.cases import Case, load_case
from lumped.study.design import VARIABLES, Design, DesignVariable
from pipeline.engine import EngineTable

SCHEMA = "suspopt.sweep/1"
MAX_POINTS = 10**7  # more needs force=True (--force)
# designs simulated and evaluated together inside a task: their ride metrics are weighted side by side
# (lumped.evaluation.kernels), while a larger chunk's signals (20 s of quarter car: 1.3 MB a design, half car
# 2.6 MB) no longer stay in the cache between the simulation and the metrics. Measured on the 20 s nonlinear
# quarter car, simulation and metrics per design: 2.4 ms alone, 1.79 ms in chunks of 16, 1.81 of 8, 1.91 of 32.
CHUNK = 16
SAMPLINGS = ("grid", "sobol", "lhs")
RIDE_COLUMNS = ("a_w", "vdv", "mtvv", "crest_factor", "tyre_force_change", "dynamic_load_coefficient",
                "min_tyre_force", "travel_range", "roll_rms", "roll_acc_weighted")
UNITS = {"a_w": "m/s^2", "vdv": "m/s^1.75", "mtvv": "m/s^2", "crest_factor": "-", "tyre_force_change": "N",
         "dynamic_load_coefficient": "-", "min_tyre_force": "N", "travel_range": "m", "roll_rms": "rad",
         "roll_acc_weighted": "rad/s^2", "speed": "m/s", "objective": "-"}


# ------------------------------------------------------------------------------------------------------
# The file

class VariableTable(StrictModel):
    """One swept design variable: an eq. 25 scale factor [-] from ``lower`` to ``upper``."""

    lower: number(0.0, lo_open=True)
    upper: number(0.0, lo_open=True)
    points: integer(2, 100000) = unset("grid points on this axis (grid sampling; default: design.grid_points)")


class SweepDesignTable(StrictModel):
    sampling: Literal[SAMPLINGS] = "grid"
    grid_points: integer(2, 100000) = Field(10, description="grid points per axis (grid sampling)")
    samples: integer(1, 10**9) = unset("number of designs (sobol, lhs sampling)")
    seed: integer(0, 2**32 - 1) = Field(0, description="seed of the sobol / lhs sample")
    variables: dict[str, VariableTable] = Field(
        default_factory=dict, description="design variables and their ranges; default: the case's own with its "
                                          "bounds. Elements not swept keep their base curve")


class OperatingPointsTable(StrictModel):
    load_states: list[NonEmptyStr] = Field(default_factory=list,
                                           description="load states the vehicle defines; [] = the vehicle's own")
    road_classes: list[Literal[ISO8608_CLASSES]] = Field(
        default_factory=list, description="ISO 8608 road classes; [] = the case's road (needs an iso8608 or "
                                          "rough road)")
    speeds_kmh: list[number(1.0, 250.0)] = Field(default_factory=list, description="[km/h]; [] = the case's speed")


class SweepSimulationTable(StrictModel):
    duration_s: number(0.1, 3600.0) = unset("run length [s]; default: the case's")
    transient_cut_s: number(0.0) = unset("[s] left out of the metrics; default: the case's")


class SweepFile(StrictModel):
    """A design sweep (``suspopt.sweep/1``)."""

    schema_: Literal[SCHEMA] = Field(alias="schema")
    case: NonEmptyStr = Field(description="shipped case name or case file")
    vehicle: str = Field("", description="vehicle description file; '' = the shipped van")
    design: SweepDesignTable = Field(default_factory=SweepDesignTable)
    operating_points: OperatingPointsTable = Field(default_factory=OperatingPointsTable)
    simulation: SweepSimulationTable = Field(default_factory=SweepSimulationTable)
    engine: EngineTable = Field(default_factory=EngineTable)
    figures: bool = True


@dataclass(frozen=True)
class OperatingPoint:
    """Where a design is evaluated: the load state (None: the vehicle's own), the ISO 8608 road class (None:
    the case's road) and the speed [m/s]."""

    load_state: str | None
    road_class: str | None
    speed: float

    def label(self) -> str:
        return ", ".join([self.load_state or "own load", f"road {self.road_class or 'of the case'}",
                          f"{self.speed * 3.6:g} km/h"])


@dataclass(frozen=True)
class SweepConfig:
    case: Case
    vehicle: str
    design: Design
    sampling: str
    grid_points: tuple[int, ...]
    samples: int | None
    seed: int
    operating_points: tuple[OperatingPoint, ...]
    engine: EngineTable
    figures: bool
    source: str = "<dict>"
    raw: dict = field(default_factory=dict, compare=False, repr=False)

    @property
    def n_designs(self) -> int:
        return int(np.prod(self.grid_points)) if self.sampling == "grid" else int(self.samples)

    @property
    def n_points(self) -> int:
        return self.n_designs * len(self.operating_points)

    def designs(self) -> np.ndarray:
        """The design vectors (n_designs, n_variables) [-], in the sweep's order (grid: the first variable
        slowest)."""
        lo, hi = self.design.lower, self.design.upper
        if self.sampling == "grid":
            axes = [np.linspace(a, b, n) for a, b, n in zip(lo, hi, self.grid_points)]
            return np.array(list(itertools.product(*axes)), dtype=float).reshape(-1, len(axes))
        from scipy.stats import qmc

        d = len(self.design)
        engine = qmc.Sobol(d, scramble=True, rng=self.seed) if self.sampling == "sobol" else \
            qmc.LatinHypercube(d, rng=self.seed)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # Sobol's balance warning for n not a power of 2
            unit = engine.random(self.samples)
        return qmc.scale(unit, lo, hi)


def sweep_from_dict(d: dict, source: str = "<dict>", force: bool = False) -> SweepConfig:
    """Validate a sweep given as plain data; every mistake is a DataFileError naming the key, raised before
    any work. More than :data:`MAX_POINTS` points need ``force``.

    ``d``: the sweep as plain data (a parsed TOML file); ``source``: its name for error messages and the base of
    relative paths.
    """
    f = validate(SweepFile, d, source)

    def fail(key, msg):
        raise DataFileError(f"{source}: [{key}] {msg}")

    try:
        case = load_case(_relative(f.case, source))
    except DataFileError as e:
        fail("case", str(e))
    sim = f.simulation
    duration = sim.duration_s if sim.duration_s is not None else case.duration
    cut = sim.transient_cut_s if sim.transient_cut_s is not None else min(case.transient_cut, 0.5 * duration)
    if cut >= duration:
        fail("simulation.transient_cut_s", f"must be shorter than the run ({duration} s)")
    case = case.with_options(duration=duration, transient_cut=cut)
    des = f.design
    if des.variables:
        variables = []
        for name, v in des.variables.items():
            if name not in VARIABLES:
                fail(f"design.variables.{name}", f"unknown design variable; use one of {', '.join(VARIABLES)}")
            if v.lower >= v.upper:
                fail(f"design.variables.{name}", f"empty range: lower {v.lower} must be below upper {v.upper}")
            variables.append(DesignVariable(name, v.lower, v.upper))
        try:
            design = Design(tuple(variables), spring=case.spring, damper=case.damper, ride_height=case.ride_height)
        except ValueError as e:
            fail("design.variables", str(e))
        points = tuple(v.points or des.grid_points for v in des.variables.values())
    else:
        design = case.design
        points = (des.grid_points,) * len(design)
    if des.sampling == "grid":
        if des.samples is not None:
            fail("design.samples", "applies to sobol and lhs sampling; a grid takes grid_points")
    elif des.samples is None:
        fail("design.samples", f"{des.sampling} sampling needs the number of designs")
    elif any(v.points is not None for v in des.variables.values()):
        fail("design.variables", f"'points' applies to grid sampling, not {des.sampling}")
    ops = f.operating_points
    for key in ("load_states", "road_classes", "speeds_kmh"):
        values = getattr(ops, key)
        if len(set(values)) != len(values):
            fail(f"operating_points.{key}", f"repeats a value: {values}")
    try:
        check_load_states(ops.load_states, f.vehicle or None)
    except DataFileError as e:
        fail("operating_points.load_states", str(e))
    road_type = case.road.get("type")
    if (ops.road_classes or ops.speeds_kmh) and road_type not in ("iso8608", "rough"):
        fail("operating_points", f"road classes and speeds need a random road (iso8608 or rough); case "
                                 f"{case.name}'s road is a {road_type} road")
    points_ops = tuple(OperatingPoint(ls, rc, sp / 3.6 if sp is not None else case.speed)
                       for ls, rc, sp in itertools.product(ops.load_states or [None], ops.road_classes or [None],
                                                           ops.speeds_kmh or [None]))
    cfg = SweepConfig(case=case, vehicle=f.vehicle, design=design, sampling=des.sampling, grid_points=points,
                      samples=des.samples, seed=des.seed, operating_points=points_ops, engine=f.engine,
                      figures=f.figures, source=source, raw=dict(d))
    if cfg.n_points > MAX_POINTS and not force:
        fail("design", f"{cfg.n_points:.3g} points ({cfg.n_designs} designs x {len(points_ops)} operating points) "
                       f"is more than {MAX_POINTS:.0e}; use --force to run it anyway")
    return cfg


def vehicle_in(path: str | None, load_state: str | None):
    """The vehicle of ``path`` (None: the shipped van) in ``load_state`` (None: its own)."""
    from lumped.vehicle.description import load_vehicle

    vehicle = load_vehicle(path)
    return vehicle if load_state is None else vehicle.with_load_state(load_state)


def check_load_states(names, vehicle_path: str | None) -> None:
    """Every name must be a load state the vehicle description defines (its ``[load_states]`` table).

    ``names``: the load states asked for; ``vehicle_path``: the vehicle description (None: the shipped one).
    """
    if not names:
        return
    from lumped.vehicle.description import load_vehicle

    vehicle = load_vehicle(vehicle_path)
    known = tuple(getattr(vehicle, "load_states", None) or ())  # descriptions without load states define none
    unknown = [n for n in names if n not in known]
    if unknown:
        raise DataFileError(f"unknown load state {', '.join(map(repr, unknown))}: {vehicle.source_file} defines "
                            + (", ".join(known) if known else "none (it has no [load_states] table)"))


def _relative(path: str, source: str) -> str:
    """A file named in a data file, relative to that file (a shipped name stays as it is)."""
    p = Path(path)
    if p.suffix and not p.is_absolute() and Path(source).is_file():
        q = Path(source).parent / p
        if q.exists():
            return str(q)
    return path


def load_sweep(path: str | Path, force: bool = False) -> SweepConfig:
    """Read and validate a sweep file (:func:`sweep_from_dict`).

    ``path``: the sweep TOML file; ``force``: allow more than MAX_POINTS points.
    """
    return sweep_from_dict(read_toml(Path(path), "sweep"), str(path), force=force)


# ------------------------------------------------------------------------------------------------------
# What a worker does

def case_at(case: Case, op: OperatingPoint) -> Case:
    """The case at an operating point: its road with the point's road class, and the speed; the road is
    lengthened to cover the run at that speed (a random road is synthesised over its whole length, so a
    longer road is a different road: the same length is kept whenever it suffices).

    ``case``: the sweep's case; ``op``: the operating point.
    """
    road = dict(case.road)
    if op.road_class is not None:
        road["road_class"] = op.road_class
    if op.speed != case.speed and "length" in road:
        road["length"] = max(float(road["length"]), op.speed * case.duration + 40.0)
    return case.with_options(road=road, speed=op.speed)


_CONTEXTS: dict[str, dict] = {}


def _context(key: str, spec: dict) -> dict:
    """The simulation problem, the calibrated objective and the objective context of one operating point,
    built once per worker process (the road synthesis and the reference runs are the costly part)."""
    ctx = _CONTEXTS.get(key)
    if ctx is not None:
        return ctx
    from lumped.study.cases import Problem, _reference_metrics
    from lumped.study.objectives import Objective, ObjectiveContext

    case: Case = spec["case"]
    problem = Problem(case, spec["vehicle"])
    octx = ObjectiveContext(t_cut=case.transient_cut, reference=problem.reference,
                            travel_limits=problem.travel_limits)
    if spec["previous"] is not None:
        prev_design = Design.from_names(**{k: spec["previous"]["design"][k] for k in ("names", "lower", "upper")},
                                        spring=case.spring, damper=case.damper, ride_height=case.ride_height)
        octx.previous = _reference_metrics(problem.simulate(spec["previous"]["x"], prev_design), case)
    objective = Objective(case.terms, normalise=case.normalise)
    objective.calibrate(problem.simulate(np.asarray(spec["start"]), case.design), octx)
    ctx = {"problem": problem, "objective": objective, "octx": octx, "design": spec["design"], "case": case,
           "buffer": {}}
    if len(_CONTEXTS) > 16:
        _CONTEXTS.clear()
    _CONTEXTS[key] = ctx
    return ctx


def sweep_batch(payload: dict, shared: dict | None = None) -> dict:
    """Evaluate one batch of designs (``x``) at one operating point; returns the batch's table as columns
    (plain numpy arrays and lists), rows in the batch's order. The point's spec is ``payload["spec"]``, or
    ``shared["specs"][payload["op"]]`` (sent to each worker once)."""
    from lumped.evaluation.ride_metrics import ride_metrics_batch
    from lumped.models import half_car, quarter_car

    spec = payload["spec"] if shared is None else shared["specs"][payload["op"]]
    ctx = _context(payload["key"], spec)
    problem, objective, octx, design, case = (ctx[k] for k in ("problem", "objective", "octx", "design", "case"))
    xs = np.asarray(payload["x"], dtype=float)
    n = len(xs)
    terms = [t.name for t in case.terms]
    cols: dict[str, np.ndarray | list] = {"objective": np.full(n, np.nan)}
    cols.update({f"term_{t}": np.full(n, np.nan) for t in terms})
    cols.update({k: np.full(n, np.nan) for k in RIDE_COLUMNS})
    comfort, status, error = [""] * n, ["ok"] * n, [""] * n
    simulate_batch = quarter_car.simulate_batch if case.model == "quarter" else half_car.simulate_batch
    for c0 in range(0, n, CHUNK):
        chunk = xs[c0:c0 + CHUNK]
        try:
            # the chunk's responses are views into the context's buffer: only their metrics leave the chunk
            responses = simulate_batch([problem.params(x, design) for x in chunk], *problem.inputs,
                                       buffer=ctx["buffer"])
        except SimulationError as e:  # e.g. a step the design cannot take
            responses = [e] * len(chunk)
        ran = [r for r in responses if not isinstance(r, SimulationError)]
        try:  # the whole chunk at once (compiled, the Wk filter once per design for the metrics and the objective)
            metrics = iter(ride_metrics_batch(ran, case.transient_cut))
        except ValueError as e:
            metrics = iter([e] * len(ran))
        for i, r in enumerate(responses, start=c0):
            try:
                if isinstance(r, SimulationError):
                    raise r
                m = next(metrics)
                if isinstance(m, ValueError):
                    raise m
                raw = objective.raw(r, octx, m)
            except (SimulationError, ValueError) as e:
                status[i], error[i] = "failed", str(e)
                continue
            cols["objective"][i] = objective.combine(raw)
            for t in terms:
                cols[f"term_{t}"][i] = raw[t]
            for k in RIDE_COLUMNS:
                v = getattr(m, k)
                cols[k][i] = np.nan if v is None else v
            comfort[i] = m.comfort
    cols.update(comfort=comfort, status=status, error=error)
    return cols


WARM_CASES = ("qc_linear_random", "qc_nonlinear_damper", "hc_linear", "hc_nonlinear")


def warm(cases: tuple[str, ...] = WARM_CASES) -> None:
    """Compile (or load from the cache) every kernel a sweep uses: quarter and half car, linear and
    nonlinear, one design and a batch, on half a second of road, and the ride metrics' loops.

    ``cases``: the paper's cases whose models are warmed (default: all four kinds of model).
    """
    from lumped.evaluation.ride_metrics import ride_metrics_batch
    from lumped.study.cases import Problem
    from lumped.vehicle.description import load_vehicle

    vehicle = load_vehicle()
    for name in cases:
        case = load_case(name)
        case = case.with_options(duration=0.5, transient_cut=0.1, road={**case.road, "length": 20.0})
        p = Problem(case, vehicle)
        x = np.ones(len(case.design))
        p.simulate(x)
        ride_metrics_batch([r for r in p.simulate_batch([x, 1.1 * x]) if not isinstance(r, Exception)], 0.1)


# ------------------------------------------------------------------------------------------------------
# The driver

def _vehicle_file(cfg: SweepConfig) -> str:
    return _relative(cfg.vehicle, cfg.source) if cfg.vehicle else ""


def _specs(cfg: SweepConfig) -> tuple[list[dict], dict | None, np.ndarray]:
    """Per operating point the spec a worker builds its context from; the previous case's optimum (for the
    comfort/handling-loss terms, optimised here once) and the start design."""
    from lumped.study.cases import run_case
    from lumped.vehicle.description import load_vehicle

    case = cfg.case
    previous, start = None, None
    if case.previous is not None:
        prev = run_case(case.previous, load_vehicle(_vehicle_file(cfg) or None))
        previous = {"design": {"names": list(prev.case.design.names), "lower": prev.case.design.lower.tolist(),
                               "upper": prev.case.design.upper.tolist()}, "x": prev.x.tolist()}
        if case.start == "previous":
            start = case.design.clip(case.design.from_axle_setting(prev.axle_setting))
    if start is None:
        start = np.asarray(case.start, dtype=float)
    # the vehicle travels as an object (17 kB pickled), so workers elsewhere need none of its files
    specs = [{"case": case_at(case, op), "vehicle": vehicle_in(_vehicle_file(cfg) or None, op.load_state), "op": op,
              "design": cfg.design, "previous": previous, "start": start.tolist()} for op in cfg.operating_points]
    return specs, previous, start


def _probe_seconds(spec: dict, xs: np.ndarray) -> float:
    """CPU time [s] per design of :func:`sweep_batch`, timed on a few designs here on one thread (CPU time,
    so that the workers starting meanwhile on the same cores do not inflate it)."""
    from pipeline.engine import one_thread

    probe = xs[:8]
    with one_thread():  # as a worker runs it
        sweep_batch({"key": "probe", "spec": spec, "x": probe})  # builds the context, compiles
        t0 = time.process_time()
        sweep_batch({"key": "probe", "spec": spec, "x": probe})
        per_design = (time.process_time() - t0) / len(probe)
    _CONTEXTS.pop("probe", None)
    return per_design


def batches_per_point(n_designs: int, n_points: int, workers: int, batch_size: int = 0,
                      seconds_per_design: float = 0.0, task_seconds: float = 1.0) -> int:
    """How many batches (tasks) each operating point's designs are cut into.

    With ``batch_size`` it is the fewest batches of at most that many designs. Otherwise the tasks take about
    ``task_seconds`` each, and their number over all operating points is a multiple of the workers, so that
    the last round of tasks keeps every worker busy (with 21 tasks of a second on two workers, one worker
    idled through the last; a sweep's outcome does not depend on its batches).

    ``n_designs``: designs per operating point; ``n_points``: operating points; ``workers``: worker processes
    the tasks run on; ``batch_size``: designs per task asked for (0: from the time); ``seconds_per_design``:
    the work of one design [s]; ``task_seconds``: the work per task aimed at [s].
    """
    if batch_size:
        return max(1, -(-n_designs // batch_size))
    total = n_designs * n_points * seconds_per_design
    k = max(1, -(-round(total / task_seconds) // n_points))  # per point, for tasks of about task_seconds
    workers = max(1, workers)
    while (k * n_points) % workers and k < n_designs:
        k += 1
    return min(k, n_designs)


def _batches(cfg: SweepConfig, per_point: int) -> list[tuple[int, int, int]]:
    """(operating point, first design, end design) of every batch, in order: each point's designs cut into
    ``per_point`` batches whose sizes differ by one at most."""
    nd = cfg.n_designs
    edges = [(i * nd) // per_point for i in range(per_point + 1)]
    return [(o, edges[i], edges[i + 1]) for o in range(len(cfg.operating_points)) for i in range(per_point)]


def _part_name(b: int) -> str:
    return f"parts/part-{b:06d}.parquet"


def _table(cfg: SweepConfig, b: tuple[int, int, int], cols: dict, xs: np.ndarray):
    import pyarrow as pa

    o, b0, b1 = b
    op = cfg.operating_points[o]
    n = b1 - b0
    data = {"point": pa.array(np.arange(o * cfg.n_designs + b0, o * cfg.n_designs + b1, dtype=np.int64)),
            "operating_point": pa.array(np.full(n, o, dtype=np.int32)),
            "load_state": pa.array([op.load_state or ""] * n, pa.string()),
            "road_class": pa.array([op.road_class or ""] * n, pa.string()),
            "speed": pa.array(np.full(n, op.speed))}
    for j, name in enumerate(cfg.design.names):
        data[name] = pa.array(xs[b0:b1, j])
    for k, v in cols.items():
        if isinstance(v, list):
            data[k] = pa.array(v, pa.string())
        else:  # no value (a failed design, roll of a quarter car) is a null, never a NaN
            v = np.asarray(v, dtype=float)
            data[k] = pa.array(v, mask=np.isnan(v))
    return pa.table(data)


def _write_parquet(path: Path, table) -> None:
    import pyarrow.parquet as pq

    from pipeline.outputs import atomic_path

    with atomic_path(path) as tmp:
        pq.write_table(table, tmp, compression="zstd")


def run_sweep(cfg: SweepConfig, out_dir: str | Path, *, resume: bool = False, scheduler: str | None = None,
              workers: int | None = None, progress=None, notify=None) -> dict:
    """Run a sweep into ``out_dir`` and return its summary (also ``out_dir/summary.json``).

    scheduler / workers override the file's [engine] table (see :class:`pipeline.engine.Engine`).
    progress(done, total, eta_s): designs done, in all, estimated time to go [s].
    notify(message): one-line messages for the user (a killed earlier sweep, what is reused).

    ``cfg``: the validated sweep; ``resume``: keep the designs of an earlier sweep in ``out_dir`` whose inputs
    and code match.
    """
    from lumped.provenance import provenance, source_digest
    from lumped.vehicle.description import load_vehicle
    from pipeline.engine import Engine, TaskFailure
    from pipeline.outputs import OutputLock, file_digest, prepare_out_dir, write_json
    from pipeline.outputs import inputs_digest as _digest
    from pipeline.outputs import vehicle_digest as _vehicle_digest
    from pipeline.plain import jsonable

    notify = notify or (lambda msg: None)
    t_start = time.perf_counter()
    out = prepare_out_dir(out_dir)
    lock = OutputLock(out, f"suspopt sweep {cfg.source} --out {out}").acquire()
    try:
        vehicle_file = _vehicle_file(cfg)
        inputs = _digest(jsonable(dataclasses.asdict(replace(cfg.case, source=""))), cfg.design.to_dict(),
                         cfg.sampling, cfg.grid_points, cfg.samples, cfg.seed,
                         [dataclasses.asdict(o) for o in cfg.operating_points],
                         _vehicle_digest(load_vehicle(vehicle_file or None)), source_digest())
        manifest = _previous_manifest(out, lock, resume, inputs, notify)
        engine_cfg = cfg.engine
        engine = Engine(scheduler=scheduler if scheduler is not None else engine_cfg.scheduler or None,
                        workers=workers if workers is not None else engine_cfg.workers, warm="pipeline.sweep:warm")
        t_engine = time.perf_counter()
        engine.start_in_background()  # the cluster and its workers' warm-up while this process prepares
        running = None  # this sweep's manifest, once written
        try:
            if engine.scheduler:  # an unreachable cluster is an error at once, before any preparation
                engine.wait_started()
            xs = cfg.designs()
            specs, previous, start = _specs(cfg)
            per_point = (manifest or {}).get("batches_per_point")
            if not per_point:
                seconds = 0.0 if engine_cfg.batch_size else _probe_seconds(specs[0], xs)
                engine.wait_started()
                per_point = batches_per_point(cfg.n_designs, len(cfg.operating_points), engine.n_workers,
                                              engine_cfg.batch_size, seconds, engine_cfg.task_seconds)
            engine.wait_started()
            t_ready = time.perf_counter()
            batches = _batches(cfg, per_point)
            batch_size = max(b1 - b0 for _, b0, b1 in batches)
            done = {}
            for b, entry in ((manifest or {}).get("parts") or {}).items():
                p = out / _part_name(int(b))
                if entry.get("status") == "complete" and p.is_file() and file_digest(p) == entry["sha256"]:
                    done[int(b)] = entry
            pending = [b for b in range(len(batches)) if b not in done]
            if done:
                notify(f"{out}: reusing {len(done)} finished batches of {len(batches)}; running {len(pending)}")
            (out / "parts").mkdir(exist_ok=True)
            prov = provenance()
            manifest = {"schema": "suspopt.sweep-manifest/1", "status": "running", "inputs": inputs,
                        "batches_per_point": per_point, "batch_size": batch_size, "batches": len(batches),
                        "points": cfg.n_points, "designs": cfg.n_designs,
                        "operating_points": [dataclasses.asdict(o) for o in cfg.operating_points],
                        "variables": list(cfg.design.names), "parts": {str(b): e for b, e in sorted(done.items())},
                        "failed": {}, "software_version": prov["software_version"], "git_commit": prov["git_commit"],
                        "engine": engine.describe(), "workers": engine.worker_pids()}
            write_json(out / "manifest.json", manifest)
            running = manifest

            def record(k: int, res) -> None:
                b = pending[k]
                if isinstance(res, TaskFailure):
                    manifest["failed"][str(b)] = str(res)
                else:
                    rel = _part_name(b)
                    _write_parquet(out / rel, _table(cfg, batches[b], res, xs))
                    manifest["parts"][str(b)] = {"status": "complete", "rows": batches[b][2] - batches[b][1],
                                                 "sha256": file_digest(out / rel)}
                write_json(out / "manifest.json", manifest)

            payloads = [{"key": f"{inputs}:{batches[b][0]}", "op": batches[b][0],
                         "x": xs[batches[b][1]:batches[b][2]]} for b in pending]
            units = [batches[b][2] - batches[b][1] for b in pending]
            n_workers = engine.n_workers if not engine.serial else 0
            t_run = time.perf_counter()
            with engine:
                engine.map(sweep_batch, payloads, on_result=record, progress=progress, units=units,
                           shared={"specs": specs})
            t_end = time.perf_counter()
        except KeyboardInterrupt:
            if running is not None:
                running["status"] = "interrupted"
                write_json(out / "manifest.json", running)
            raise
        finally:
            engine.close()
        status = "failed" if manifest["failed"] else "complete"
        files = {}
        if status == "complete":
            _join_parts(out, len(batches))
            files["sweep.parquet"] = {"status": "complete", "bytes": (out / "sweep.parquet").stat().st_size,
                                      "sha256": file_digest(out / "sweep.parquet"), "inputs": inputs}
            if cfg.figures:
                from pipeline.plots import sweep_figures

                for p in sweep_figures(out / "sweep.parquet", cfg, out / "figures"):
                    rel = str(p.relative_to(out))
                    files[rel] = {"status": "complete", "bytes": p.stat().st_size, "sha256": file_digest(p),
                                  "inputs": inputs}
        manifest["status"] = status
        write_json(out / "manifest.json", manifest)
        n_run = sum(units)
        ran = engine.timings
        timings = {"total": time.perf_counter() - t_start, "engine_start": t_ready - t_engine,
                   "designs": t_end - t_run, "with_engine_start": t_end - t_engine,
                   "tasks": max(t.end for t in ran) - min(t.start for t in ran) if ran else 0.0}
        summary = {"schema": "suspopt.sweep-summary/1", "status": status, "source": cfg.source,
                   "config": jsonable(cfg.raw), "case": cfg.case.name, "model": cfg.case.model,
                   "variables": list(cfg.design.names), "sampling": cfg.sampling, "designs": cfg.n_designs,
                   "operating_points": [dataclasses.asdict(o) for o in cfg.operating_points],
                   "points": cfg.n_points, "batch_size": batch_size, "batches": len(batches),
                   "batches_reused": len(done), "batches_run": len(pending), "failed": manifest["failed"],
                   "engine": manifest["engine"], "workers": n_workers,
                   "timings_s": timings, **_rates(n_run, timings), "scheduling": engine.overhead(),
                   "start_design": start.tolist(),
                   "files": files, "software_version": prov["software_version"], "git_commit": prov["git_commit"],
                   "git_dirty": prov["git_dirty"], "units": UNITS}
        write_json(out / "summary.json", summary)
        return summary
    finally:
        lock.release()


def _rates(n: int, timings: dict) -> dict:
    """Designs per second of a sweep that ran ``n`` designs, by three clocks (``timings`` [s], see
    :func:`run_sweep`): from the first task's start to the last task's end in the workers (the sweep proper,
    what the throughput target is judged on: the one-core rates it is compared with leave their own
    compilation and set-up out), over the engine's map (sending the tasks and gathering the results), and
    from the engine's start on (the cluster, the workers' warm-up and this process's preparation, partly at
    the same time)."""
    def rate(seconds):
        return n / seconds if n and seconds > 0 else None

    return {"rate_designs_per_s": rate(timings["tasks"]), "rate_map_designs_per_s": rate(timings["designs"]),
            "rate_with_engine_start_designs_per_s": rate(timings["with_engine_start"])}


def _join_parts(out: Path, n_batches: int) -> None:
    """sweep.parquet: the parts in batch order, streamed (never the whole table in memory)."""
    import pyarrow.parquet as pq

    from pipeline.outputs import atomic_path

    path = out / "sweep.parquet"
    with atomic_path(path) as tmp:
        writer = None
        try:
            for b in range(n_batches):
                t = pq.read_table(out / _part_name(b))
                if writer is None:
                    writer = pq.ParquetWriter(tmp, t.schema, compression="zstd")
                writer.write_table(t)
        finally:
            if writer is not None:
                writer.close()


def _previous_manifest(out: Path, lock, resume: bool, inputs: str, notify) -> dict | None:
    """The manifest of an earlier sweep in ``out`` if ``resume`` and its inputs match; otherwise the earlier
    sweep's files are removed (a clean folder) and None is returned."""
    path = out / "manifest.json"
    prev = None
    if path.is_file():
        try:
            prev = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            prev = None
    held = lock.previous
    if held and not held.get("released", True):
        notify(f"{out}: the previous sweep (pid {held.get('pid')}, started {held.get('started')}) did not finish: "
               "it was killed or crashed; " + ("resuming from its finished batches" if resume else
                                               "starting a clean folder (--resume would keep its finished batches)"))
    if resume and prev is not None and prev.get("inputs") != inputs:
        notify(f"{out}: the earlier sweep had other inputs or code; starting a clean folder")
    elif resume and prev is not None:
        return prev
    for p in list(out.glob("parts/part-*.parquet")) + list(out.glob("parts/*.partial")) \
            + [out / "sweep.parquet", out / "summary.json", path] + list(out.glob("figures/sweep_*")):
        if p.is_file():
            p.unlink()
    return None


def describe_points(cfg: SweepConfig) -> str:
    """One line saying what the sweep evaluates (designs, operating points, case).

    ``cfg``: the validated sweep.
    """
    ops = cfg.operating_points
    what = (f"{cfg.n_designs} designs ({cfg.sampling} over {', '.join(cfg.design.names)})" +
            (f" x {len(ops)} operating points" if len(ops) > 1 else f" at {ops[0].label()}"))
    return f"{what} = {cfg.n_points} points of case {cfg.case.name}"

