"""The landscapes' batched evaluation gives every design the values of its own one-by-one evaluation, bit
for bit: the ISO 2631 weighting of many signals side by side, the ride terms of a batch reduced together, the
linear designs of a batch integrated together."""

import numpy as np
import pytest
import scipy.signal as sps

from lumped.evaluation import iso2631
from lumped.models.response import TimeResponse
from lumped.study import cases
from lumped.study.objectives import Objective, ObjectiveContext, Term, metric_values_batch


def bits(a):
    return np.ascontiguousarray(a, dtype=float).view(np.int64)


@pytest.mark.parametrize("shape", [(21, 3001), (2, 3, 1501), (1, 40)])
def test_weighting_many_signals_equals_sosfilt_one_by_one(shape):
    rng = np.random.default_rng(3)
    x = rng.standard_normal(shape) * rng.uniform(0.1, 10.0, shape[:-1] + (1,))
    x.flags.writeable = False  # read-only inputs too (a road's cached arrays are)
    sos = iso2631.design_weighting("Wk", 1000.0)
    ref = np.stack([sps.sosfilt(sos, r) for r in x.reshape(-1, shape[-1])]).reshape(shape)
    assert np.array_equal(bits(iso2631.apply_weighting(x, 1000.0, "Wk")), bits(ref))
    one = np.array([iso2631.weighted_rms(r, 1000.0, "Wk", t_cut=0.013) for r in x.reshape(-1, shape[-1])])
    assert np.array_equal(bits(iso2631.weighted_rms(x, 1000.0, "Wk", t_cut=0.013).ravel()), bits(one))


def _setup(name, vehicle):
    case = cases.load_case(name).with_options(duration=6.0, transient_cut=2.0)
    if case.road["type"] == "chirp":
        case = case.with_options(road={**case.road, "duration": 6.0})
    problem = cases.Problem(case, vehicle)
    ctx = ObjectiveContext(t_cut=case.transient_cut, reference=problem.reference,
                           travel_limits=problem.travel_limits)
    if case.previous is not None:
        ctx.previous = {"body_acceleration": 0.5, "tyre_force_change": 1500.0}
    x0 = np.array(case.start) if case.start != "previous" else np.ones(len(case.design))
    objective = Objective(case.terms, normalise=case.normalise)
    objective.calibrate(problem.simulate(x0), ctx)
    # the box's corners and centre (two of hc_linear's engage a stop: the RK4 fallback of a linear design)
    lo, hi = np.asarray(case.design.lower), np.asarray(case.design.upper)
    xs = [lo, hi, np.array([lo[0], hi[1], *lo[2:]]), np.array([hi[0], lo[1], *hi[2:]]), 0.5 * (lo + hi), x0]
    xs += [0.5 * (x + x0) for x in xs[:5]]  # eleven: more than one chunk of metric_values_batch
    return case, problem, ctx, objective, xs


@pytest.mark.parametrize("name", ["qc_linear_chirp", "qc_linear_random", "qc_nonlinear_damper", "hc_linear",
                                  "hc_nonlinear", "hc_roll"])
def test_a_batch_evaluates_every_design_as_alone(name, vehicle):
    case, problem, ctx, objective, xs = _setup(name, vehicle)
    batch = cases.evaluate_designs(problem, objective, ctx, xs)
    # the batch computed the case's basic terms itself (none left to the per-design fallback)
    runs = problem.simulate_batch(xs)
    values = metric_values_batch(runs, ctx, case.terms)
    fields = {"body_acceleration": "a_w", "tyre_force_change": "tyre_force_change", "roll": "roll_rms",
              "tyre_acceleration_deviation": "tyre_acceleration_deviation", "comfort_loss": "a_w",
              "handling_loss": "tyre_force_change"}
    assert all(getattr(m, fields[t.name]) is not None for m in values for t in case.terms)
    for x, got in zip(xs, batch):
        want = objective(problem.simulate(x), ctx)
        assert got[0] == want[0] and got[1] == want[1]  # exact: the same bits
        assert np.array_equal(bits(list(got[1].values())), bits(list(want[1].values())))


def test_a_bad_response_in_a_batch_gets_its_own_error(vehicle):
    case, problem, ctx, objective, xs = _setup("hc_roll", vehicle)
    good = problem.simulate_batch(xs[:3])
    r = good[1]
    sig = {k: np.array(r[k]) for k in r.names}
    sig["a_s"][500] = np.nan
    bad = TimeResponse(r.t, sig, r.units, r.info)
    out = objective.evaluate_batch([good[0], bad, good[2]], ctx)
    with pytest.raises(ValueError) as alone:
        objective(bad, ctx)
    assert isinstance(out[1], ValueError) and str(out[1]) == str(alone.value)
    assert out[0] == objective(good[0], ctx) and out[2] == objective(good[2], ctx)
    # a quarter car has no roll: the batch leaves it to the term, which says so
    qc = _setup("qc_linear_random", vehicle)
    runs = qc[1].simulate_batch(qc[4][:2])
    values = metric_values_batch(runs, qc[2], [Term("roll", 1.0)])
    assert all(m.roll_rms is None for m in values)
    with pytest.raises(ValueError, match="half car"):
        Objective((Term("roll", 1.0),), normalise=False).raw(runs[0], qc[2], values[0])
