"""Objective terms of the optimisation cases, composable by name.

Each term maps a simulated response (and, where it needs one, a reference response or reference values)
to a non-negative number. The objective of a case is

    I = sum_i w_i * T_i / N_i

with the weights w_i of the case file and the normalisers N_i explained below. Terms (paper equation
numbers in brackets):

``body_acceleration``  (eq. 28, I1; eq. 29, 30 first term)
    r.m.s. of the ISO 2631-1 Wk-weighted body acceleration after the transient cut [m/s^2].
``tyre_acceleration_deviation``  (eq. 28, I2)
    mean square of (a_u - a_u,ref) over the run, divided by the mean square of a_u,ref [-]: the
    deviation of the wheel ("tyre") acceleration history from that of a known linear reference
    suspension on the same road. The paper writes I2 = z''_u - z''_u,desired and calls it "the penalty
    function of the tyre acceleration"; as a scalar we take the quadratic penalty (mean square). The
    r.m.s. (a norm) would have a cone-shaped minimum at the reference, which SQP cannot balance against
    I1: measured on Case 1, the r.m.s. form put the optimum exactly on the reference design whatever the
    weights, the mean-square form puts it between the start and the reference.
``tyre_force_change``  (eq. 29, 30 second term)
    max - min of the tyre force over the run [N]; for the half car the larger of the two wheels.
``roll``  (eq. 30, 31 third term)
    r.m.s. body roll angle [rad] (half car).
``comfort_loss`` / ``handling_loss``  (eq. 31-33)
    C_lost = Z_s - 1.1 Z_s,opt and H_lost = dF - 1.1 dF_opt, with Z_s,opt and dF_opt the metrics of the
    previous optimum (case 5) *re-evaluated on this case's road* -- the paper compares with case 5's
    optimum, but case 6 runs on a rougher road, and only the same road makes the comparison meaningful.
    The paper says "the body acceleration is allowed to exceed [that of the previous case by] 10 %. An
    excess of more than 10 % is penalized". Taken literally, eq. 32 is linear in Z_s (a negative C_lost
    would reward comfort below the allowance, and the 1.1 would be an irrelevant constant). We implement
    the stated intent as an exact (hinge) penalty, relative to the reference value:

        C_lost = max(0, Z_s / Z_s,opt - 1.1)

    so below the 10 % allowance the term is zero and the optimiser is free to trade comfort for roll,
    and every percent beyond it costs w_1/100. ``formulation = "literal"`` gives eq. 32 as printed
    (Z_s/Z_s,opt - 1.1, may be negative) for comparison. This reading explains the paper's result
    (comfort 9.95 % worse, i.e. just inside the allowance).

Analytic benchmark terms (the classic white-noise quarter-car results, see :mod:`lumped.study.analytic`):

``rms_body_acceleration``  unweighted r.m.s. body acceleration after the cut [m/s^2];
``rms_dynamic_tyre_load``  r.m.s. of the tyre force about its static value [N] (worst wheel);
``rms_suspension_travel``  r.m.s. of the travel about its static value [m] (worst side).

Literature alternatives (paper section "Performance criteria available in the literature"):

``max_acceleration_penalty`` (eq. 13): max |a_s| + M * sum c_i^2 with c_i the violations of the
    suspension travel limits (travel beyond the bump/rebound stop clearances) [m], M the penalty parameter.
``score`` (eq. 14-16): a unit-free score per metric, 1 - exp(-(C - bound) / (3 (C - x))) with ideal
    value C, combined by weights and normalised (eq. 16); we return 1 - total score so that lower is
    better.
``combined_index`` (eq. 17): sqrt(a_w^T a_w + alpha_w^T alpha_w) of the Wk-weighted heave and We-weighted
    roll acceleration histories (half car; pitch is absent from the half car).
``acceleration_ratio`` / ``tyre_force_ratio`` (eq. 21-22): r.m.s. body acceleration, and r.m.s. dynamic
    tyre force, divided by those of a reference passive suspension on the same road.

Normalisation: a weighted sum of quantities in different units means nothing unless they are scaled.
Every term is divided by its value for the case's *initial design* (the start point), so each starts at
1 and a weight is the relative importance of a relative change. Terms that are already relative
(comfort/handling loss, the ratios, the score) are not rescaled; a term that needs scaling but is zero
at the start (e.g. the tyre acceleration deviation when the start is the reference design) is an error
that says so. ``normalise = false`` in a case file switches the start-point scaling off.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from lumped.evaluation import iso2631
from lumped.evaluation.ride_metrics import RideMetrics
from lumped.evaluation.ride_metrics import tyre_force_change as _force_change
from lumped.models.response import TimeResponse


def _is_half(r: TimeResponse) -> bool:
    return r.info.get("model") == "half_car"


def _tyre_forces(r: TimeResponse) -> list[np.ndarray]:
    return [r["F_tyre_L"], r["F_tyre_R"]] if _is_half(r) else [r["F_tyre"]]


def _wheel_acc(r: TimeResponse) -> np.ndarray:
    return r["a_u"]


def body_acceleration(r: TimeResponse, t_cut: float) -> float:
    """Eq. 28 I1: r.m.s. of the Wk-weighted body acceleration after the cut [m/s^2].

    ``r``: the response; ``t_cut``: transient cut from the start of the run [s].
    """
    return iso2631.weighted_rms(r["a_s"], r.fs, "Wk", t_cut=t_cut)


def tyre_force_change(r: TimeResponse, t_cut: float) -> float:
    """Eq. 29: max - min of the tyre force after the cut [N] (worst wheel).

    ``r``: the response; ``t_cut``: transient cut from the start of the run [s].
    """
    c = r.cut(t_cut)
    return max(_force_change(f) for f in _tyre_forces(c))


def roll(r: TimeResponse, t_cut: float) -> float:
    """Eq. 30: r.m.s. body roll angle after the cut [rad].

    ``r``: the half-car response; ``t_cut``: transient cut from the start of the run [s].
    """
    if not _is_half(r):
        raise ValueError("the roll term needs the half car")
    phi = r.cut(t_cut)["phi_s"]
    return float(np.sqrt(np.mean(phi * phi)))


def tyre_acceleration_deviation(r: TimeResponse, t_cut: float, reference: TimeResponse) -> float:
    """Eq. 28 I2: mean((a_u - a_u,ref)^2) / mean(a_u,ref^2) after the cut [-].

    ``r``: the response; ``t_cut``: transient cut from the start of the run [s]; ``reference``: the reference
    suspension's response on the same road and time grid.
    """
    a, b = _wheel_acc(r.cut(t_cut)), _wheel_acc(reference.cut(t_cut))
    if a.shape != b.shape:
        raise ValueError("the reference response must be on the same road and time grid")
    d = a - b
    return float(np.mean(d * d) / np.mean(b * b))


def max_acceleration_penalty(r: TimeResponse, t_cut: float, penalty: float, travel_limits: tuple[float, float]):
    """Eq. 13: max |a_s| [m/s^2] + M sum c_i^2, c_i = travel beyond (-rebound, +bump) limits [m].

    ``r``: the response; ``t_cut``: transient cut from the start of the run [s]; ``penalty``: the weight M [1/(m
    s^2)] of the summed squared travel beyond the limits (per sample); ``travel_limits``: (rebound, bump)
    clearances from the design ride height [m].
    """
    c = r.cut(t_cut)
    travels = [c["travel_L"], c["travel_R"]] if _is_half(r) else [c["travel"]]
    lo, hi = -travel_limits[0], travel_limits[1]
    viol = sum(float(np.sum(np.maximum(0.0, s - hi) ** 2 + np.maximum(0.0, lo - s) ** 2)) for s in travels)
    return float(np.max(np.abs(c["a_s"]))) + penalty * viol


def score(value: float, ideal: float, bound: float) -> float:
    """Eq. 14-15 (ref. [4]): unit-free score of one metric with ideal value C = ``ideal``:
    score = 1 - exp(-(C - bound) / (3 (C - x))), which is 1 at x = C and 1 - e^(-1/3) = 0.283 at the
    bound (the paper: "100 for the ideal score and 28.3 at the bound"); on the other side of C the score
    is 1 (a metric better than ideal is not penalised).

    ``value``: the metric's value x [unit of the metric]; ``ideal``: its ideal value C [unit of the metric];
    ``bound``: the value scored 0.283 [unit of the metric].
    """
    if bound == ideal:
        raise ValueError("score bound must differ from the ideal value")
    u = (value - ideal) / (bound - ideal)
    return 1.0 - math.exp(-1.0 / (3.0 * u)) if u > 0.0 else 1.0


def combined_index(r: TimeResponse, t_cut: float) -> float:
    """Eq. 17: sqrt(z''^T z'' + phi''^T phi'') of the weighted heave (Wk) and roll (We) acceleration
    histories, per sample (r.m.s. form) [m/s^2 and rad/s^2 combined, as in ref. [11]].

    ``r``: the response; ``t_cut``: transient cut from the start of the run [s].
    """
    fs = r.fs
    start = r.t.size - r.cut(t_cut).t.size
    z = iso2631.apply_weighting(r["a_s"], fs, "Wk")[start:]
    total = float(np.mean(z * z))
    if _is_half(r):
        p = iso2631.apply_weighting(r["alpha_s"], fs, "We")[start:]
        total += float(np.mean(p * p))
    return math.sqrt(total)


def rms_dynamic_tyre_load(r: TimeResponse, t_cut: float) -> float:
    """r.m.s. of the tyre force about its static value after the cut [N] (worst wheel).

    ``r``: the response; ``t_cut``: transient cut from the start of the run [s].
    """
    static = r.info["static_tyre_force"]
    return max(float(np.sqrt(np.mean((f - static) ** 2))) for f in _tyre_forces(r.cut(t_cut)))


def rms_body_acceleration(r: TimeResponse, t_cut: float) -> float:
    """Unweighted r.m.s. body acceleration after the cut [m/s^2].

    ``r``: the response; ``t_cut``: transient cut from the start of the run [s].
    """
    a = r.cut(t_cut)["a_s"]
    return float(np.sqrt(np.mean(a * a)))


def rms_suspension_travel(r: TimeResponse, t_cut: float) -> float:
    """r.m.s. of the suspension travel about its static value after the cut [m] (worst side).

    ``r``: the response; ``t_cut``: transient cut from the start of the run [s].
    """
    c = r.cut(t_cut)
    s0 = r.info["static_travel"]
    travels = [c["travel_L"], c["travel_R"]] if _is_half(r) else [c["travel"]]
    return max(float(np.sqrt(np.mean((s - s0) ** 2))) for s in travels)


def acceleration_ratio(r: TimeResponse, t_cut: float, reference: TimeResponse) -> float:
    """Eq. 21: |a_s|_rms / |a_s,ref|_rms (unweighted, as in ref. [19]).

    ``r``: the response; ``t_cut``: transient cut from the start of the run [s]; ``reference``: the reference
    suspension's response on the same road.
    """
    a = r.cut(t_cut)["a_s"]
    b = reference.cut(t_cut)["a_s"]
    return float(np.sqrt(np.mean(a * a)) / np.sqrt(np.mean(b * b)))


def tyre_force_ratio(r: TimeResponse, t_cut: float, reference: TimeResponse) -> float:
    """Eq. 22: r.m.s. dynamic tyre force over that of the reference passive suspension.

    ``r``: the response; ``t_cut``: transient cut from the start of the run [s]; ``reference``: the reference
    suspension's response on the same road.
    """
    return rms_dynamic_tyre_load(r, t_cut) / rms_dynamic_tyre_load(reference, t_cut)


# ------------------------------------------------------------------------------------------------------
# Term specifications and the composed objective

TERMS = ("body_acceleration", "tyre_acceleration_deviation", "tyre_force_change", "roll", "comfort_loss",
         "handling_loss", "max_acceleration_penalty", "score", "combined_index", "acceleration_ratio",
         "tyre_force_ratio", "rms_body_acceleration", "rms_dynamic_tyre_load", "rms_suspension_travel")
_NEEDS_REFERENCE_RESPONSE = {"tyre_acceleration_deviation", "acceleration_ratio", "tyre_force_ratio"}
_SELF_NORMALISED = {"comfort_loss", "handling_loss", "score", "acceleration_ratio", "tyre_force_ratio"}
# basic terms that are ride metrics (lumped.evaluation.ride_metrics) of the same response after the same cut:
# the same definition, so a caller that has the metrics (a sweep) need not weight and cut the signals again
RIDE_METRIC_TERMS = {"body_acceleration": "a_w", "tyre_force_change": "tyre_force_change", "roll": "roll_rms"}
UNITS = {"body_acceleration": "m/s^2", "tyre_acceleration_deviation": "-", "tyre_force_change": "N",
         "roll": "rad", "comfort_loss": "-", "handling_loss": "-", "max_acceleration_penalty": "m/s^2",
         "score": "-", "combined_index": "m/s^2", "acceleration_ratio": "-", "tyre_force_ratio": "-",
         "rms_body_acceleration": "m/s^2", "rms_dynamic_tyre_load": "N", "rms_suspension_travel": "m"}


@dataclass(frozen=True)
class MetricValues:
    """The ride metrics an objective takes from :data:`RIDE_METRIC_TERMS`, and the terms of
    :data:`_BATCHED_TERMS`, for one response (None: not computed; :func:`evaluate_term` then computes the term
    itself). :func:`metric_values_batch` gives them for the responses of a batch."""

    a_w: float | None = None  # m/s^2, body_acceleration
    tyre_force_change: float | None = None  # N
    roll_rms: float | None = None  # rad
    tyre_acceleration_deviation: float | None = None  # -, against the context's reference response


_METRICS_CHUNK = 8  # runs whose signals metric_values_batch stacks at a time
# terms besides the ride metrics that a batch computes for all its runs at once (MetricValues' field of that name)
_BATCHED_TERMS = {"tyre_acceleration_deviation"}


def _needed_metrics(terms) -> set[str]:
    """The terms of :data:`RIDE_METRIC_TERMS` and :data:`_BATCHED_TERMS` that ``terms`` evaluate, inside the
    composed ones too."""
    need = set()
    for t in terms:
        if t.name in RIDE_METRIC_TERMS or t.name in _BATCHED_TERMS:
            need.add(t.name)
        elif t.name == "comfort_loss":
            need.add("body_acceleration")
        elif t.name == "handling_loss":
            need.add("tyre_force_change")
        elif t.name == "score" and isinstance(t.options.get("metrics"), dict):
            need.update(n for n in t.options["metrics"] if n in RIDE_METRIC_TERMS)
    return need


def metric_values_batch(responses: list[TimeResponse], ctx: ObjectiveContext, terms) -> list[MetricValues]:
    """:class:`MetricValues` of each of ``responses`` (runs on one time grid, e.g. a landscape's batch) for the
    basic terms that ``terms`` use, each the value the term's own function gives for that response, bit for
    bit: the signals of all runs stacked in rows and reduced along them (numpy reduces each row as it does the
    signal alone; the body accelerations are Wk-weighted side by side, :func:`iso2631.apply_weighting`), and
    what is the same for every run (the cut, the reference response's part) taken once. A quantity that cannot
    be computed for the whole batch (a non-finite signal, the roll of a quarter car) is None, so that each
    response's own term computes it, or says what is wrong.

    ``responses``: the simulated responses; ``ctx``: the objective's context (its transient cut [s] and
    reference response); ``terms``: the objective's :class:`Term` s.
    """
    t_cut = ctx.t_cut
    if not responses:
        return []
    r0 = responses[0]
    need = _needed_metrics(terms)
    if not need or any(r.t is not r0.t and not np.array_equal(r.t, r0.t) for r in responses[1:]):
        return [MetricValues() for _ in responses]
    try:
        start = r0.t.size - r0.cut(t_cut).t.size  # TimeResponse.cut's first sample
    except ValueError:  # each term says so itself
        return [MetricValues() for _ in responses]
    half = all(_is_half(r) for r in responses)
    wheels = None if any(_is_half(r) for r in responses) and not half else \
        ("F_tyre_L", "F_tyre_R") if half else ("F_tyre",)
    ref = None  # the reference response's wheel acceleration after the cut and its mean square, once
    if "tyre_acceleration_deviation" in need and ctx.reference is not None:
        b = _wheel_acc(ctx.reference.cut(t_cut))
        if r0.t.size - start == b.shape[0]:  # else each term says so
            ref = (b, np.mean(b * b))
    out: list[MetricValues] = []
    # in chunks whose signals stay in the cache (32 runs of 40 s are 10 MB a signal)
    for c0 in range(0, len(responses), _METRICS_CHUNK):
        chunk = responses[c0:c0 + _METRICS_CHUNK]

        def rows(name, first=0, chunk=chunk):
            return np.stack([r[name][first:] for r in chunk])

        values: dict[str, list] = {}
        if "body_acceleration" in need:
            try:
                values["a_w"] = iso2631.weighted_rms(rows("a_s"), r0.fs, "Wk", t_cut=t_cut).tolist()
            except ValueError:  # a non-finite signal: each response's own term names it
                pass
        if "tyre_force_change" in need and wheels is not None:
            ptp = [np.ptp(rows(name, start), axis=-1).tolist() for name in wheels]
            values["tyre_force_change"] = [max(v) for v in zip(*ptp)]  # Python's max, as the term takes it
        if "roll" in need and half:
            phi = rows("phi_s", start)
            values["roll_rms"] = np.sqrt(np.mean(phi * phi, axis=-1)).tolist()
        if ref is not None:
            d = rows("a_u", start) - ref[0]
            values["tyre_acceleration_deviation"] = (np.mean(d * d, axis=-1) / ref[1]).tolist()
        out.extend(MetricValues(**{k: v[i] for k, v in values.items()}) for i in range(len(chunk)))
    return out


@dataclass(frozen=True)
class Term:
    """One weighted term of an objective. ``options`` carries term-specific settings:
    comfort/handling loss: ``allowance`` (default 0.1) and ``formulation`` ("hinge" | "literal");
    max_acceleration_penalty: ``penalty`` M [s^2/m^... per m^2] (default 1e4);
    score: ``metrics`` = {name: [ideal, bound]} of the basic terms it scores."""

    name: str
    weight: float
    options: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.name not in TERMS:
            raise ValueError(f"unknown objective term {self.name!r}; known: {', '.join(TERMS)}")
        if not (isinstance(self.weight, (int, float)) and math.isfinite(self.weight) and self.weight >= 0.0):
            raise ValueError(f"weight of {self.name} must be a finite number >= 0, got {self.weight!r}")


@dataclass
class ObjectiveContext:
    """What the terms may need besides the response: the transient cut [s], a reference response (same
    road; for I2 and eq. 21-22), reference metric values (for the comfort/handling loss) and the travel
    limits (rebound, bump clearance) [m] for eq. 13."""

    t_cut: float
    reference: TimeResponse | None = None
    previous: dict[str, float] | None = None
    travel_limits: tuple[float, float] = (math.inf, math.inf)


def evaluate_term(term: Term, r: TimeResponse, ctx: ObjectiveContext,
                  metrics: RideMetrics | MetricValues | None = None) -> float:
    """Raw value of one term (before weighting and start-point normalisation).

    ``term``: the term (name and options); ``r``: the response; ``ctx``: what the term may need besides the
    response (transient cut, reference); ``metrics``: the ride metrics of ``r`` after ``ctx.t_cut``, if the
    caller has them (a :class:`RideMetrics`, or the :class:`MetricValues` of :func:`metric_values_batch`): the
    terms of :data:`RIDE_METRIC_TERMS` (also inside the comfort/handling loss and the score) take their values
    from there instead of computing them again.
    """
    n, o, tc = term.name, term.options, ctx.t_cut
    if metrics is not None:
        known = getattr(metrics, RIDE_METRIC_TERMS.get(n, n), None) if n in RIDE_METRIC_TERMS or n in _BATCHED_TERMS \
            else None
        if known is not None:
            return float(known)
    if n in _NEEDS_REFERENCE_RESPONSE and ctx.reference is None:
        raise ValueError(f"objective term {n} needs a reference suspension (the case's [reference] table)")
    if n == "body_acceleration":
        return body_acceleration(r, tc)
    if n == "tyre_force_change":
        return tyre_force_change(r, tc)
    if n == "roll":
        return roll(r, tc)
    if n == "tyre_acceleration_deviation":
        return tyre_acceleration_deviation(r, tc, ctx.reference)
    if n in ("comfort_loss", "handling_loss"):
        base = "body_acceleration" if n == "comfort_loss" else "tyre_force_change"
        if not ctx.previous or base not in ctx.previous:
            raise ValueError(f"objective term {n} needs the previous optimum's {base} (the case's 'previous')")
        value = evaluate_term(Term(base, 1.0), r, ctx, metrics)
        excess = value / ctx.previous[base] - (1.0 + float(o.get("allowance", 0.1)))  # eq. 32, 33
        formulation = o.get("formulation", "hinge")
        if formulation == "hinge":
            return max(0.0, excess)
        if formulation == "literal":
            return excess
        raise ValueError(f"{n}: formulation must be 'hinge' or 'literal', got {formulation!r}")
    if n == "max_acceleration_penalty":
        return max_acceleration_penalty(r, tc, float(o.get("penalty", 1e4)), ctx.travel_limits)
    if n == "score":
        scored = o.get("metrics")
        if not isinstance(scored, dict) or not scored:
            raise ValueError("the score term needs options.metrics = {term: [ideal, bound], ...}")
        total = wsum = 0.0
        for name, spec in scored.items():
            ideal, bound, *rest = spec
            w = float(rest[0]) if rest else 1.0
            total += w * score(evaluate_term(Term(name, 1.0), r, ctx, metrics), float(ideal), float(bound))
            wsum += w
        return 1.0 - total / wsum  # eq. 16, so that lower is better
    if n == "combined_index":
        return combined_index(r, tc)
    if n == "acceleration_ratio":
        return acceleration_ratio(r, tc, ctx.reference)
    if n == "tyre_force_ratio":
        return tyre_force_ratio(r, tc, ctx.reference)
    if n == "rms_body_acceleration":
        return rms_body_acceleration(r, tc)
    if n == "rms_dynamic_tyre_load":
        return rms_dynamic_tyre_load(r, tc)
    if n == "rms_suspension_travel":
        return rms_suspension_travel(r, tc)
    raise AssertionError(n)


@dataclass
class Objective:
    """I = sum_i w_i T_i / N_i. Call :meth:`calibrate` with the start design's response first (it sets
    the normalisers N_i); then :meth:`__call__` returns (I, {term: raw value})."""

    terms: tuple[Term, ...]
    normalise: bool = True
    scales: dict[str, float] = field(default_factory=dict)

    def __post_init__(self):
        if not self.terms:
            raise ValueError("an objective needs at least one term")
        if all(t.weight == 0.0 for t in self.terms):
            raise ValueError("all objective weights are zero: there is nothing to minimise")
        names = [t.name for t in self.terms]
        if len(set(names)) != len(names):
            raise ValueError(f"objective terms repeat: {names}")

    def raw(self, r: TimeResponse, ctx: ObjectiveContext,
            metrics: RideMetrics | MetricValues | None = None) -> dict[str, float]:
        """Raw value of every term of the objective on response ``r`` (ValueError naming a term that is not
        finite).

        ``r``: the response; ``ctx``: what the terms may need besides the response; ``metrics``: the ride
        metrics of ``r`` after ``ctx.t_cut`` if the caller has them (see :func:`evaluate_term`).
        """
        vals = {t.name: evaluate_term(t, r, ctx, metrics) for t in self.terms}
        for k, v in vals.items():
            if not math.isfinite(v):
                raise ValueError(f"objective term {k} is not finite ({v})")
        return vals

    def calibrate(self, r0: TimeResponse, ctx: ObjectiveContext) -> dict[str, float]:
        """Set N_i from the start design's response (or 1 where a term is self-normalised or
        normalisation is off). A zero start value of a term that needs scaling is an error.

        ``r0``: the start design's response; ``ctx``: what the terms may need besides the response.
        """
        raw = self.raw(r0, ctx)
        for t in self.terms:
            if not self.normalise or t.name in _SELF_NORMALISED:
                self.scales[t.name] = 1.0
            else:
                if raw[t.name] <= 0.0:
                    raise ValueError(f"cannot normalise objective term {t.name}: it is {raw[t.name]} at the start "
                                     "design (is the start the reference design?); move the start or set "
                                     "objective.normalise = false")
                self.scales[t.name] = raw[t.name]
        return raw

    def combine(self, raw: dict[str, float]) -> float:
        """The objective I = sum w_i J_i / N_i of raw term values (after :meth:`calibrate`).

        ``raw``: {term name: raw value} [unit of each term, as in UNITS] from :meth:`raw`.
        """
        if not self.scales:
            raise RuntimeError("Objective.calibrate must be called before evaluating")
        return float(sum(t.weight * raw[t.name] / self.scales[t.name] for t in self.terms))

    def __call__(self, r: TimeResponse, ctx: ObjectiveContext) -> tuple[float, dict[str, float]]:
        raw = self.raw(r, ctx)
        return self.combine(raw), raw

    def evaluate_batch(self, responses: list[TimeResponse], ctx: ObjectiveContext) -> list:
        """(I, {term: raw value}) of each of ``responses`` (runs on one time grid), or the ValueError that
        :meth:`__call__` raises for it: the same values to the bit, the basic ride terms of all runs computed
        together (:func:`metric_values_batch`).

        ``responses``: the simulated responses; ``ctx``: what the terms may need besides the response.
        """
        out: list = []
        for r, m in zip(responses, metric_values_batch(responses, ctx, self.terms)):
            try:
                raw = self.raw(r, ctx, m)
            except ValueError as e:
                out.append(e)
                continue
            out.append((self.combine(raw), raw))
        return out
