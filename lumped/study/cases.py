"""The paper's optimisation cases as data, and running them.

A case file (``lumped/data/cases/*.toml``, strictly validated by :class:`CaseFile`, one model per table;
JSON Schema ``lumped/data/schemas/case.schema.json``) names the model, the characteristic
variants, the road, speed, duration, transient cut, the objective terms with their weights, the design
variables (eq. 25 scale factors) with bounds and start point, and the optimiser. :func:`run_case` builds
the lumped model from the vehicle description, simulates each design the optimiser asks for, evaluates
the objective, and returns a :class:`CaseResult` with the optimum, the full history, the metrics of the
start and optimum designs, and (on request) the objective landscape over two scale factors computed in
one batched, parallel sweep.

The design variables (eq. 25 scale factors with bounds) are a :class:`~lumped.study.design.Design`.
"""

from __future__ import annotations

import math
import re
import time
from dataclasses import MISSING, dataclass, field, fields, replace
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, model_validator

from lumped.errors import DataFileError, SimulationError, read_toml
from lumped.evaluation.ride_metrics import RideMetrics, ride_metrics
from lumped.excitation import inputs, road_from_dict
from lumped.excitation.road_files import RoadTable
from lumped.models import half_car, quarter_car
from lumped.schema import NonEmptyStr, StrictModel, integer, number, unset, validate
from lumped.study.damper_shape import ShapeSpec, ShapeTable
from lumped.study.design import VARIABLES, Design
from lumped.study.objectives import (
    TERMS,
    Objective,
    ObjectiveContext,
    Term,
    body_acceleration,
    roll,
    tyre_force_change,
)
from lumped.study.operating_points import RobustSpec, RobustTable, check_robust_table
from lumped.study.search import GLOBAL_STAGES, LOCAL_METHODS, METHODS, OptimisationResult, minimise_global
from lumped.vehicle.characteristics import RIDE_HEIGHT_MODES
from lumped.vehicle.description import Vehicle, load_vehicle
from lumped.vehicle.suspension_set import VARIANTS, AxleSetting, ScaledElementsTable

SCHEMA = "suspopt.case/1"
GROUPS = ("paper", "benchmark", "beyond")
_CASE_DIR = "data/cases"
LANDSCAPE_BATCH = 32  # designs simulated together in the landscape sweep


# ------------------------------------------------------------------------------------------------------
# Case description

@dataclass(frozen=True)
class Case:
    """One optimisation case (see the module docstring and the shipped files for the keys)."""

    name: str
    title: str
    paper: str
    model: str  # "quarter" | "half"
    spring: str  # characteristic variants: "linear" | "nonlinear"
    damper: str
    road: dict
    speed: float  # m/s
    duration: float  # s
    dt: float  # s
    transient_cut: float  # s
    tyre_envelope: bool
    tyre_liftoff: bool
    ride_height: str  # what a scaled spring keeps: "preserved" | "free_length"
    terms: tuple[Term, ...]
    normalise: bool
    design: Design  # the design variables with their bounds
    start: tuple[float, ...] | str  # numbers, or "previous" (the previous case's optimum)
    method: str = "slsqp"
    max_iterations: int = 100
    tolerance: float = 1e-6
    fd_step: float = 1e-4
    seed: int = 0
    global_stage: str = "grid"  # "grid": global stage before the local runs (see lumped.study.search); "none"
    global_points: int = 7  # grid points per design variable of the global stage (without a landscape)
    polish: int = 3  # global points polished by the local method, besides the start
    tyre_damping: bool = True  # False: the tyre's radial damping is left out (analytic benchmark cases)
    reference: dict | None = None  # {"spring": variant, "damper": variant, "spring_scale", "damper_scale"}
    previous: str | None = None  # name of the case whose optimum this case starts from / compares with
    landscape: dict = field(default_factory=lambda: {"n": 40})
    source: str = ""
    group: str = "paper"  # "paper": one of the paper's six cases; "benchmark": an analytic check; "beyond"
    load_state: str | None = None  # the vehicle's load state; None: its design state (the paper's condition)
    shape: ShapeSpec | None = None  # a damper shape case (lumped.study.shape): bounds and constraints
    robust: RobustSpec | None = None  # a robust case (lumped.study.robust): operating points and statistic

    def with_options(self, **changes) -> Case:
        """A copy with some fields replaced (e.g. a shorter duration for a quick run).

        ``changes``: field names of :class:`Case` and their new values.
        """
        return replace(self, **changes)


# ------------------------------------------------------------------------------------------------------
# The file's schema: one model per table

_DEFAULTS = {f.name: f.default for f in fields(Case) if f.default is not MISSING}
_Factor = number(0.0, lo_open=True)  # an eq. 25 scale factor [-]
_Factors = Annotated[list[_Factor], Field(min_length=1)]


class SimulationTable(StrictModel):
    speed: number(0.1, 100.0) = Field(description="[m/s]")
    duration: number(0.1, 3600.0) = Field(description="[s]")
    dt: number(1e-5, 0.01) = Field(description="integration step [s]")
    transient_cut: number(0.0) = Field(description="[s] left out of the objective; shorter than the duration")
    tyre_envelope: bool = True
    tyre_liftoff: bool = True
    ride_height: Literal[RIDE_HEIGHT_MODES] = Field("preserved", description="what a scaled spring keeps")
    tyre_damping: bool = Field(True, description="false: leave out the tyre's radial damping (analytic "
                                                 "benchmark cases; a damped tyre passes a white road velocity "
                                                 "into the tyre force)")


class TermTable(StrictModel):
    name: Literal[TERMS]
    weight: number(0.0)
    options: dict[str, Any] = Field(default_factory=dict, description="term-specific settings (see Term)")


class ObjectiveTable(StrictModel):
    terms: Annotated[list[TermTable], Field(min_length=1)]
    normalise: bool = True


class DesignTable(StrictModel):
    """The design variables (eq. 25 scale factors [-]), their bounds and the start point, one entry per
    variable in each list."""

    variables: Annotated[list[Literal[VARIABLES]], Field(min_length=1)]
    start: _Factors | Literal["previous"] = Field(description="numbers, or 'previous' (the previous case's optimum)")
    lower: _Factors
    upper: _Factors

    @model_validator(mode="after")
    def _one_value_per_variable(self):
        n = len(self.variables)
        for key in ("start", "lower", "upper"):
            v = getattr(self, key)
            if v != "previous" and len(v) != n:
                raise ValueError(f"{key} must be a list of {n} numbers (one per variable), got {len(v)}")
        return self


class OptimiserTable(StrictModel):
    method: Literal[METHODS]
    max_iterations: integer(1, 10000) = _DEFAULTS["max_iterations"]
    tolerance: number(1e-14, 1.0) = _DEFAULTS["tolerance"]
    fd_step: number(1e-9, 0.1) = _DEFAULTS["fd_step"]
    seed: integer(0, 2**32 - 1) = _DEFAULTS["seed"]
    global_stage: Literal[GLOBAL_STAGES] = Field(
        _DEFAULTS["global_stage"], description="'grid': evaluate a grid (the landscape, when one is computed) "
        "before the local runs and polish its best points; 'none': one local run from the start")
    global_points: integer(2, 50) = Field(_DEFAULTS["global_points"],
                                          description="grid points per design variable of the global stage")
    polish: integer(0, 20) = Field(_DEFAULTS["polish"], description="global points polished besides the start")


class LandscapeTable(StrictModel):
    n: integer(2, 400) = Field(description="grid points per axis")
    lower: Annotated[list[_Factor], Field(min_length=2, max_length=2)] = unset("default: the design's bounds")
    upper: Annotated[list[_Factor], Field(min_length=2, max_length=2)] = unset("default: the design's bounds")


class CaseFile(StrictModel):
    """An optimisation case file (``suspopt.case/1``)."""

    schema_: Literal[SCHEMA] = Field(alias="schema")
    name: NonEmptyStr
    title: NonEmptyStr
    paper: str = ""
    group: Literal[GROUPS] = Field("paper", description="'paper': one of the paper's six cases; 'benchmark': "
                                                        "an analytic benchmark case; 'beyond': robust, shape")
    model: Literal["quarter", "half"]
    spring: Literal[VARIANTS]
    damper: Literal[VARIANTS]
    road: RoadTable
    simulation: SimulationTable
    objective: ObjectiveTable
    design: DesignTable
    optimiser: OptimiserTable
    reference: ScaledElementsTable = unset("the reference suspension of eq. 21-22 and the ratio terms")
    previous: str = unset("the case whose optimum this case starts from and compares with")
    landscape: LandscapeTable = unset("objective landscape over the first two design variables")
    load_state: NonEmptyStr = unset("the vehicle's load state (e.g. empty, half, gvw); default: its design "
                                    "state, half payload for the shipped van")
    shape: ShapeTable = unset("damper shape optimisation: the valve parameters' bounds and the manufacturing "
                              "constraints (lumped/study/damper_shape.py)")
    robust: RobustTable = unset("robust optimisation over operating points (load states x ISO 8608 road classes x "
                                "speeds) with an aggregate statistic (lumped/study/robust.py)")


def case_from_dict(d: dict, source: str = "case") -> Case:
    """Validate a case table (the parsed TOML) and build a :class:`Case`.

    ``d``: the parsed case table; ``source``: the file's name for error messages.
    """
    src = source
    c = validate(CaseFile, d, src)

    def fail(key, msg):
        raise DataFileError(f"{src}: [{key}] {msg}")

    sim = c.simulation
    if sim.transient_cut >= sim.duration:
        fail("simulation.transient_cut", f"must be shorter than the duration ({sim.duration} s)")
    terms = []
    for i, t in enumerate(c.objective.terms):
        try:
            terms.append(Term(t.name, t.weight, dict(t.options)))
        except ValueError as e:
            fail(f"objective.terms[{i}]", str(e))
    if all(t.weight == 0.0 for t in terms):
        fail("objective.terms", "all weights are zero: there is nothing to minimise")
    des = c.design
    try:
        design = Design.from_names(des.variables, des.lower, des.upper, spring=c.spring, damper=c.damper,
                                   ride_height=sim.ride_height)
    except ValueError as e:
        fail("design", str(e))
    start = des.start if des.start == "previous" else tuple(des.start)
    if start != "previous" and not design.contains(start):
        fail("design.start", f"the start point {list(start)} lies outside the bounds")
    if start == "previous" and c.previous is None:
        fail("design.start", "'previous' needs a top-level 'previous = \"<case name>\"'")
    reference = AxleSetting.from_table(c.reference).to_dict() if c.reference is not None else None
    needs_ref = {"tyre_acceleration_deviation", "acceleration_ratio", "tyre_force_ratio"}
    if any(t.name in needs_ref for t in terms) and reference is None:
        fail("reference", "the objective needs a reference suspension: add a [reference] table")
    needs_prev = {"comfort_loss", "handling_loss"}
    if any(t.name in needs_prev for t in terms) and c.previous is None:
        fail("previous", "comfort/handling loss terms need 'previous = \"<case name>\"'")
    if c.model == "quarter" and any(t.name == "roll" for t in terms):
        fail("objective.terms", "the roll term needs the half car (model = \"half\")")
    shape = None
    if c.shape is not None:
        shape = ShapeSpec.from_table(c.shape)
        try:
            shape.check_feasible()
        except ValueError as e:
            fail("shape", str(e).removeprefix("shape: "))
    robust = None
    if c.robust is not None:
        if c.shape is not None:
            fail("robust", "a case is either robust or a damper shape case, not both")
        if c.load_state is not None:
            fail("load_state", "a robust case takes its load states from [robust.load_states]; remove load_state")
        if start == "previous":
            fail("design.start", "a robust case needs its own start design (numbers)")
        try:
            check_robust_table(d["road"], sim.duration, c.robust)
        except ValueError as e:
            m = re.match(r"\[([^\]]+)\] (.*)", str(e))
            fail(m.group(1), m.group(2))
        robust = RobustSpec.from_table(c.robust)
    opt = c.optimiser
    return Case(name=c.name, title=c.title, paper=c.paper, group=c.group, model=c.model, spring=c.spring,
                damper=c.damper,
                road=dict(d["road"]), speed=sim.speed, duration=sim.duration, dt=sim.dt,
                transient_cut=sim.transient_cut, tyre_envelope=sim.tyre_envelope, tyre_liftoff=sim.tyre_liftoff,
                tyre_damping=sim.tyre_damping, global_stage=opt.global_stage, global_points=opt.global_points,
                polish=opt.polish,
                ride_height=sim.ride_height, terms=tuple(terms), normalise=c.objective.normalise, design=design,
                start=start, method=opt.method, max_iterations=opt.max_iterations, tolerance=opt.tolerance,
                fd_step=opt.fd_step, seed=opt.seed, reference=reference, previous=c.previous,
                landscape=dict(d.get("landscape", {"n": 40})), source=src, load_state=c.load_state,
                shape=shape, robust=robust)


def list_cases() -> list[str]:
    """Names of the shipped case presets by their file number: the paper's six in its order (1-6), then
    the analytic benchmark cases (7-)."""
    root = resources.files("lumped") / _CASE_DIR
    files = [p for p in root.iterdir() if p.name.endswith(".toml")]
    return [p.name[:-5].split("_", 1)[1] for p in sorted(files, key=lambda p: int(p.name.split("_", 1)[0]))]


def paper_cases() -> list[str]:
    """The paper's six cases, in its order (the other presets, ``group = "benchmark"``, are the analytic
    benchmark cases of :mod:`lumped.study.analytic`)."""
    return [n for n in list_cases() if load_case(n).group == "paper"]


def load_case(name_or_path: str | Path) -> Case:
    """A shipped preset by name (see :func:`list_cases`) or a case file by path.

    ``name_or_path``: a preset's name (e.g. "qc_linear") or the path of a case TOML file.
    """
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        if not p.is_file():
            raise DataFileError(f"{p}: case file not found")
        path = p
    else:
        root = resources.files("lumped") / _CASE_DIR
        matches = [q for q in root.iterdir() if q.name.endswith(f"_{name_or_path}.toml")]
        if not matches:
            raise DataFileError(f"unknown case {name_or_path!r}; the shipped cases are: {', '.join(list_cases())}")
        path = Path(str(matches[0]))
    return case_from_dict(read_toml(path, "case"), str(path))


# ------------------------------------------------------------------------------------------------------
# The problem: design vector -> simulated response -> objective

class Problem:
    """The simulation side of a case: the base model from the vehicle, the road inputs (built once) and
    the reference responses. ``params(x)`` gives the model parameters of a design vector of the case's
    :class:`Design` (or of another design with the same model), ``simulate(x)`` its response."""

    def __init__(self, case: Case, vehicle: Vehicle):
        self.case = case
        try:
            vehicle = vehicle.with_load_state(case.load_state)
        except ValueError as e:
            raise DataFileError(f"{case.source}: [load_state] {e}") from None
        self.vehicle = vehicle
        geo = vehicle.geometry
        self.road = road_from_dict(case.road, context={"track_width": geo.track_rear}
                                   if case.road.get("type") in ("iso8608", "rough") else None)
        c = case
        if c.model == "quarter":
            self.base = self._from_vehicle(c.spring, c.damper)
            env = vehicle.tyre_contact_length("front") if c.tyre_envelope else 0.0
            self.inputs = (inputs.from_road(self.road, c.speed, c.duration, c.dt, "left", envelope_length=env),)
            self.axle = "front"
        else:
            self.base = self._from_vehicle(c.spring, c.damper)
            env = vehicle.tyre_contact_length("rear") if c.tyre_envelope else 0.0
            self.inputs = tuple(inputs.from_road(self.road, c.speed, c.duration, c.dt, side, envelope_length=env)
                                for side in ("left", "right"))
            self.axle = "rear"
        self._sprung_cache: dict = {}
        leg = self.base.leg
        self.travel_limits = (leg.rebound_stop.clearance, leg.bump_stop.clearance)
        self.reference = None
        if c.reference is not None:
            ref = AxleSetting.from_dict(c.reference, "reference")
            rp = self._from_vehicle(ref.spring, ref.damper)
            self.reference = self.simulate_params(rp.with_scales(spring=ref.spring_scale, damper=ref.damper_scale,
                                                                 ride_height=ref.ride_height))

    def _from_vehicle(self, spring: str, damper: str):
        """The case's model of the vehicle with the given variants (and without tyre damping if the case
        says so)."""
        model = quarter_car.QuarterCarParams if self.case.model == "quarter" else half_car.HalfCarParams
        p = model.from_vehicle(self.vehicle, spring, damper, self.case.tyre_liftoff)
        return p if self.case.tyre_damping else replace(p, tyre_damping=0.0)

    def params(self, x, design: Design | None = None):
        """Model parameters of design vector ``x`` of ``design`` (default: this case's). The elements a
        design does not vary keep their base curves.

        The spring side of a design (the scaled spring, its design deflection for the ride height and the
        static travel, two root solves) depends on the spring's scale factors alone, and designs of a grid or
        an optimiser's finite differences share them: it is kept per spring scale (:meth:`_sprung`), so the
        result is the same object a fresh solve gives, bit for bit.

        ``x``: the design vector (its scale factors [-]); ``design``: the design it belongs to.
        """
        s = (design or self.case.design).scales(x)
        spring, damper = s.get("spring"), s.get("damper")
        sprung = self.base if spring is None else self._sprung(spring)
        sprung.static_travel  # noqa: B018 (solved once per spring scale; with_scales hands it to the dampers')
        return sprung.with_scales(damper=damper, ride_height=self.case.ride_height)

    def _sprung(self, spring: tuple[float, float]):
        """The base model with only its spring scaled by the (compression, extension) factors ``spring`` [-],
        its static travel solved; kept for the last few hundred spring scales."""
        cache = self._sprung_cache
        p = cache.get(spring)
        if p is None:
            if len(cache) >= 256:
                cache.clear()
            p = cache[spring] = self.base.with_scales(spring=spring, ride_height=self.case.ride_height)
            p.static_travel  # noqa: B018 (solved once here, shared by every design with this spring)
        return p

    def simulate_params(self, p):
        """Response of the case's model with parameters ``p`` on the case's road."""
        if self.case.model == "quarter":
            return quarter_car.simulate(p, *self.inputs)
        return half_car.simulate(p, *self.inputs)

    def simulate(self, x, design: Design | None = None):
        """Response of design vector ``x`` of ``design`` (default: this case's)."""
        return self.simulate_params(self.params(x, design))

    def simulate_batch(self, xs, buffer: dict | None = None) -> list:
        """Responses of the design vectors ``xs`` in one batch (nonlinear ones in parallel); a failed design
        gives its :class:`SimulationError` in its place.

        ``xs``: design vectors of the case's design (values of its scale factors [-]); ``buffer``: a dict kept
        between batches whose RK4 output array is reused (the responses are then valid until the next batch
        with it; :func:`lumped.models.batch.simulate_designs`), or None.
        """
        return self.simulate_designs([self.params(x) for x in xs], buffer)

    def simulate_designs(self, designs, buffer: dict | None = None) -> list:
        """Responses of the model parameters ``designs`` on the case's road, nonlinear ones in parallel (a
        :class:`SimulationError` in place of a failed run).

        ``designs``: the model parameters; ``buffer``: as for :meth:`simulate_batch`.
        """
        if self.case.model == "quarter":
            return quarter_car.simulate_batch(designs, *self.inputs, buffer=buffer)
        return half_car.simulate_batch(designs, *self.inputs, buffer=buffer)



@dataclass
class Landscape:
    """Objective over a grid of two design variables (paper Fig. 24, 28), the other variables held at
    ``centre``; NaN where a run failed (``failed`` of them, the first reason in ``failure``)."""

    variables: tuple[str, str]
    x: np.ndarray  # grid of the first variable
    y: np.ndarray  # grid of the second variable
    value: np.ndarray  # (len(y), len(x))
    terms: dict[str, np.ndarray]
    failed: int
    wall_time: float
    centre: np.ndarray | None = None  # the design vector whose other variables the grid keeps
    failure: str = ""

    def points(self) -> np.ndarray:
        """The grid's design vectors, (n_y * n_x, n_variables), in the order of ``value.ravel()``."""
        base = np.zeros(2) if self.centre is None else np.asarray(self.centre, dtype=float)
        pts = np.repeat(base[None, :], self.x.size * self.y.size, axis=0)
        gx, gy = np.meshgrid(self.x, self.y)
        pts[:, 0], pts[:, 1] = gx.ravel(), gy.ravel()
        return pts

    def minimum(self) -> tuple[np.ndarray, float]:
        """(design vector, objective) of the lowest grid point (ValueError if every point failed)."""
        v = self.value.ravel()
        if not np.isfinite(v).any():
            raise ValueError(f"every point of the landscape failed ({self.failure})")
        i = int(np.nanargmin(v))
        return self.points()[i], float(v[i])

    @property
    def resolution(self) -> float:
        """How much the objective changes between the grid minimum and its direct neighbours (the
        largest such change) [-]: a design within one grid cell of the minimum may be this much above
        it without the grid being able to tell."""
        v = self.value
        iy, ix = np.unravel_index(int(np.nanargmin(v)), v.shape)
        near = [v[j, i] for j, i in ((iy - 1, ix), (iy + 1, ix), (iy, ix - 1), (iy, ix + 1))
                if 0 <= j < v.shape[0] and 0 <= i < v.shape[1] and np.isfinite(v[j, i])]
        return float(max(near) - v[iy, ix]) if near else 0.0


@dataclass
class CaseResult:
    """Everything a run of a case produced (responses are kept in memory for plots, not serialised)."""

    case: Case
    optimisation: OptimisationResult
    start: np.ndarray
    start_terms: dict[str, float]
    start_metrics: RideMetrics
    optimum_metrics: RideMetrics
    axle: str
    axle_setting: AxleSetting
    normalisers: dict[str, float]
    previous: dict | None = None  # reference metrics of the previous optimum on this road (case 6)
    comparison: dict | None = None  # relative changes against the previous optimum
    timings: dict = field(default_factory=dict)
    landscape: Landscape | None = None  # the objective landscape, when the run computed one
    problem: Problem | None = field(default=None, repr=False)
    objective: Objective | None = field(default=None, repr=False)
    context: ObjectiveContext | None = field(default=None, repr=False)
    start_response: object = field(default=None, repr=False)
    optimum_response: object = field(default=None, repr=False)

    @property
    def x(self) -> np.ndarray:
        return self.optimisation.x

    def check_landscape(self, land: Landscape) -> bool:
        """Compare the optimum with a landscape computed after the run: if a grid point is lower, the
        result is marked as not converged and its message says where and by how much. Returns True if
        the optimum is no worse than every grid point.

        ``land``: a landscape of this result's case (:func:`landscape`).
        """
        if not np.isfinite(land.value).any():
            return True
        x, v = land.minimum()
        return not self.optimisation.note_better_point(x, v, f"{land.x.size} x {land.y.size} landscape")

    def to_dict(self) -> dict:
        c = self.case
        return {
            "case": c.name, "title": c.title, "paper": c.paper, "model": c.model, "spring": c.spring,
            "damper": c.damper, "road": c.road, "speed_m_s": c.speed, "duration_s": c.duration, "dt_s": c.dt,
            "transient_cut_s": c.transient_cut, "tyre_damping": c.tyre_damping,
            "objective": [{"name": t.name, "weight": t.weight, "options": t.options} for t in c.terms],
            "normalisers": self.normalisers, "variables": list(c.design.names),
            "bounds": [list(b) for b in c.design.bounds], "start": [float(v) for v in self.start],
            "start_terms": self.start_terms, "optimum": c.design.values(self.x),
            "optimum_terms": self.optimisation.terms, "optimisation": self.optimisation.to_dict(),
            "start_metrics": self.start_metrics.to_dict(), "optimum_metrics": self.optimum_metrics.to_dict(),
            "axle": self.axle, "axle_setting": self.axle_setting.to_dict(), "previous": self.previous,
            "comparison": self.comparison, "timings_s": self.timings,
        }


def _reference_metrics(r, case: Case) -> dict[str, float]:
    vals = {"body_acceleration": body_acceleration(r, case.transient_cut),
            "tyre_force_change": tyre_force_change(r, case.transient_cut)}
    if case.model == "half":
        vals["roll"] = roll(r, case.transient_cut)
    return vals


def evaluate_designs(problem: Problem, objective: Objective, ctx: ObjectiveContext, xs, progress=None,
                     simulate=None) -> list:
    """(``objective``, {term: raw value}) of each design vector of ``xs`` on ``problem`` with the objective
    context ``ctx``, or the exception that stopped it
    (a diverged or unstable simulation, a non-finite term); simulated in batches, in parallel.
    ``progress`` is called with (designs done, designs in all) after each batch. ``simulate`` maps a list
    of design vectors to their responses (default: ``problem.simulate_batch``, the case's design).

    ``problem``: the case's simulation problem; ``objective``: the objective that scores a response; ``ctx``:
    its context (normalisation, reference); ``xs``: the design vectors (scale factors [-]).
    """
    xs = list(xs)
    if simulate is None:
        # one output array for the RK4 runs of every batch (a batch's responses are scored before the next
        # batch overwrites it): a fresh one per batch (80 MB for 32 half cars of 20 s) costs its page faults
        buffer: dict = {}

        def simulate(batch):
            return problem.simulate_batch(batch, buffer)
    out: list = []
    # batches of a few dozen designs: parallel inside a batch, memory bounded (a 40 x 40 half-car grid
    # of 20 s runs would need 4 GB at once); the batch's objectives together, bit for bit one by one's
    for b0 in range(0, len(xs), LANDSCAPE_BATCH):
        rs = simulate(xs[b0:b0 + LANDSCAPE_BATCH])
        values = iter(objective.evaluate_batch([r for r in rs if not isinstance(r, Exception)], ctx))
        out.extend(r if isinstance(r, Exception) else next(values) for r in rs)
        if progress is not None:
            progress(len(out), len(xs))
    return out


def _landscape(problem: Problem, objective: Objective, ctx: ObjectiveContext, design: Design, centre,
               n: int, lower, upper, progress=None) -> Landscape:
    if len(design) < 2:
        raise ValueError("a landscape needs at least two design variables")
    t0 = time.perf_counter()
    gx, gy = np.linspace(lower[0], upper[0], n), np.linspace(lower[1], upper[1], n)
    land = Landscape((design.names[0], design.names[1]), gx, gy, np.full((n, n), np.nan), {}, 0, 0.0,
                     np.array(centre, dtype=float))
    value = land.value.ravel()
    terms = {t.name: np.full(n * n, np.nan) for t in objective.terms}
    for i, o in enumerate(evaluate_designs(problem, objective, ctx, land.points(), progress)):
        if isinstance(o, Exception):
            land.failed += 1
            land.failure = land.failure or str(o)
            continue
        value[i] = o[0]
        for k, a in o[1].items():
            terms[k][i] = a
    land.terms = {k: a.reshape(n, n) for k, a in terms.items()}
    land.wall_time = time.perf_counter() - t0
    return land


def _landscape_box(case: Case, n, lower, upper):
    d = case.design
    n = int(n or case.landscape.get("n", 40))
    lo = np.asarray(lower if lower is not None else case.landscape.get("lower", d.lower[:2]), dtype=float)
    hi = np.asarray(upper if upper is not None else case.landscape.get("upper", d.upper[:2]), dtype=float)
    return n, lo, hi


def run_case(case: Case | str, vehicle: Vehicle | None = None, previous: CaseResult | None = None,
             progress=None, method: str | None = None, landscape_n: int | None = None,
             global_stage: str | None = None, stage_progress=None, landscape_progress=None) -> CaseResult:
    """Optimise one case, global stage then local runs (see :mod:`lumped.study.search`).

    ``previous`` is the result of the case named in ``case.previous`` (run first if not given); ``method``
    overrides the case's optimiser and ``global_stage`` its global stage ("grid" | "none").
    ``landscape_n`` (2 or more variables) computes the n x n objective landscape over the first two
    variables (the others at the start) before the local runs and uses it as the global stage (with
    global stage "none", or a global method, it is only compared with the optimum); it is returned in
    ``result.landscape``.
    ``progress`` is called with each iteration of each local run, ``stage_progress`` with a line per stage,
    ``landscape_progress`` with (designs done, designs in all) during the landscape.

    ``case``: a :class:`Case`, a preset's name or a case file's path; ``vehicle``: the vehicle (default: the
    shipped one).
    """
    t0 = time.perf_counter()
    case = load_case(case) if isinstance(case, (str, Path)) else case
    vehicle = vehicle or load_vehicle()
    if case.previous is not None and previous is None:
        previous = run_case(case.previous, vehicle)
    if previous is not None:
        pc = previous.case
        if (pc.model, pc.spring, pc.damper) != (case.model, case.spring, case.damper):
            raise DataFileError(f"{case.source}: [previous] case {pc.name} is a {pc.model} car with "
                                f"{pc.spring} spring and {pc.damper} damper; {case.name} needs the same model")
    problem = Problem(case, vehicle)
    t_setup = time.perf_counter()
    ctx = ObjectiveContext(t_cut=case.transient_cut, reference=problem.reference,
                           travel_limits=problem.travel_limits)
    if previous is not None:
        # the previous optimum's metrics on THIS case's road (see the lumped.study.objectives docstring)
        ctx.previous = _reference_metrics(problem.simulate(previous.x, previous.case.design), case)
    design = case.design
    if case.start == "previous":
        x0 = design.clip(design.from_axle_setting(previous.axle_setting))
    else:
        x0 = np.array(case.start)
    objective = Objective(case.terms, normalise=case.normalise)
    try:
        r0 = problem.simulate(x0)
    except (SimulationError, ValueError) as e:
        raise SimulationError(f"{case.source}: the start design {design.values(x0)} cannot be simulated: "
                              f"{e}") from None
    start_terms = objective.calibrate(r0, ctx)
    stage = global_stage or case.global_stage
    land = None
    if landscape_n and len(design) >= 2:
        if stage_progress is not None:
            stage_progress(f"objective landscape {int(landscape_n)}^2 points")
        land = _landscape(problem, objective, ctx, design, x0, *_landscape_box(case, landscape_n, None, None),
                          landscape_progress)
    method = method or case.method
    candidates = None
    if land is not None and stage == "grid" and method in LOCAL_METHODS:
        terms = [{k: float(a.ravel()[i]) for k, a in land.terms.items()} for i in range(land.value.size)]
        candidates = (land.points(), land.value.ravel(), terms)
    t_land = time.perf_counter()

    def fun(x):
        return objective(problem.simulate(x), ctx)

    opt = minimise_global(fun, x0, design.bounds, method=method, global_stage=stage,
                          grid=case.global_points, polish=case.polish, candidates=candidates,
                          evaluate_many=lambda xs: evaluate_designs(problem, objective, ctx, xs),
                          max_iterations=case.max_iterations, tolerance=case.tolerance, fd_step=case.fd_step,
                          seed=case.seed, progress=progress, stage_progress=stage_progress)
    if not math.isfinite(opt.value):
        raise SimulationError(f"{case.source}: no design could be evaluated: {opt.message}")
    t_opt = time.perf_counter()
    r_opt = problem.simulate(opt.x)
    comparison = None
    if ctx.previous is not None:
        now = _reference_metrics(r_opt, case)
        comparison = {f"{k}_change": now[k] / ctx.previous[k] - 1.0 for k in ctx.previous}
        comparison["comfort_change_percent"] = 100.0 * comparison["body_acceleration_change"]
        comparison["handling_change_percent"] = 100.0 * comparison["tyre_force_change_change"]
    result = CaseResult(
        case=case, optimisation=opt, start=x0, start_terms=start_terms,
        start_metrics=ride_metrics(r0, case.transient_cut), optimum_metrics=ride_metrics(r_opt, case.transient_cut),
        axle=problem.axle, axle_setting=design.axle_setting(opt.x), normalisers=dict(objective.scales),
        previous=ctx.previous, comparison=comparison,
        timings={"setup": t_setup - t0, "landscape": t_land - t_setup, "optimisation": t_opt - t_land,
                 "total": time.perf_counter() - t0},
        landscape=land, problem=problem, objective=objective, context=ctx, start_response=r0,
        optimum_response=r_opt)
    if land is not None and candidates is None:
        result.check_landscape(land)
    return result


def landscape(result: CaseResult, n: int | None = None, lower=None, upper=None, progress=None) -> Landscape:
    """Evaluate the objective of ``result``'s case on an n x n grid of its first two design variables
    (others held at the optimum), in one batched simulation (parallel over designs). Failed designs
    (diverged, or too stiff for the time step) are NaN and counted; the sweep goes on. ``progress`` is
    called with (designs done, designs in all) after each batch.

    ``result``: a case result; ``n``: grid points per variable (default the case's); ``lower``, ``upper``: the
    grid's bounds of the first two variables (default the design's bounds) [-].
    """
    n, lo, hi = _landscape_box(result.case, n, lower, upper)
    return _landscape(result.problem, result.objective, result.context, result.case.design, result.x, n, lo, hi,
                      progress)


_PAPER_LABEL = re.compile(r"(qc|quarter[ _-]*car|hc|half[ _-]*car)[ _-]*(?:case)?[ _-]*(\d+)", re.IGNORECASE)


def resolve_case_name(text: str) -> str:
    """A shipped case named as the user may know it: its name (``qc_nonlinear_damper``), its number in
    ``suspopt cases`` (``3``) or the paper's label (``"QC case 3"``, ``"quarter car Case 3"``, ``"hc1"``).
    A path or an unknown name is returned unchanged (``load_case`` then says what is known).

    ``text``: what the user typed.
    """
    names = list_cases()
    t = text.strip()
    if t.isdigit():
        k = int(t)
        if not 1 <= k <= len(names):
            raise DataFileError(f"there is no case {k}: the shipped cases are numbered 1 to {len(names)} "
                                "(see 'suspopt cases')")
        return names[k - 1]
    m = _PAPER_LABEL.fullmatch(t)
    if m:
        model = "quarter car" if m.group(1).lower().startswith("q") else "half car"
        label = f"{model} case {int(m.group(2))}"
        for name in names:
            paper = load_case(name).paper.lower()
            if paper == label or paper.startswith(label + ","):
                return name
        raise DataFileError(f"no shipped case is the paper's {label!r} (see 'suspopt cases')")
    return text
