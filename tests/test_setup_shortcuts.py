"""The shortcuts of a design's model set-up give the exact results of the full set-up (issue 21): the cheap
RK4 step-size proof is never less safe than the eigenvalue check, the spring side shared between designs
is the one a fresh solve gives, and a sweep's columns are bit-identical to those of the full set-up."""

import numpy as np
import pytest

from lumped.models import half_car, kernels, quarter_car, stability
from lumped.study.cases import Problem, load_case
from lumped.vehicle.description import load_vehicle
from pipeline.sweep import _context, _specs, sweep_batch, sweep_from_dict


def _bases():
    v = load_vehicle()
    variants = [(s, d) for s in ("linear", "nonlinear") for d in ("linear", "nonlinear")]
    return ([quarter_car.QuarterCarParams.from_vehicle(v, s, d) for s, d in variants]
            + [half_car.HalfCarParams.from_vehicle(v, s, d) for s, d in variants])


def test_the_step_size_proof_is_never_less_safe_than_the_eigenvalue_check():
    """On 960 designs (both models, every spring/damper variant, scale factors 0.1-10 for the spring and
    0.1-30 for the damper, separately per branch) and steps from 0.1 to 1.05 of each design's exact limit:
    whenever the bound proves a step stable, the exact check passes it too; and the bound is not vacuous."""
    rng = np.random.default_rng(11)
    fractions = np.array([0.1, 0.3, 0.5, 0.8, 0.95, 1.0, 1.05])
    proven = np.zeros(fractions.size, dtype=int)
    n = 0
    for base in _bases():
        for _ in range(120):
            spring = tuple(np.exp(rng.uniform(np.log(0.1), np.log(10.0), 2)))
            damper = tuple(np.exp(rng.uniform(np.log(0.1), np.log(30.0), 2)))
            p = base.with_scales(spring=spring, damper=damper)
            k, c = kernels.leg_max_rates(p.leg)
            kb, cb = stability.leg_rate_bounds(p.leg)
            assert abs(k) <= kb and abs(c) <= cb
            limit = p.max_stable_dt
            for j, dt in enumerate(limit * fractions):
                if p.certainly_stable(dt):
                    assert dt <= limit
                    proven[j] += 1
            n += 1
    assert proven[-2:].sum() == 0  # at and beyond the limit nothing is proven
    # a tenth of the limit (the shipped cases run at 0.07-0.08 of it) is proven for every design, 0.3 for most
    assert proven[0] == n and proven[1] > 0.9 * n


def test_the_shipped_cases_are_proven_stable_without_the_eigenvalues():
    vehicle = load_vehicle()
    for name in ("qc_nonlinear_damper", "hc_nonlinear"):
        case = load_case(name)
        p = Problem(case, vehicle).params(np.ones(len(case.design)))
        assert p.certainly_stable(case.dt) and "max_stable_dt" not in p.__dict__


@pytest.mark.parametrize("case_name", ["qc_nonlinear_damper", "hc_nonlinear"])
def test_the_shared_spring_side_is_what_a_fresh_solve_gives(case_name):
    """Problem.params keeps the spring side per spring scale; every field of the model, its static travel and
    its packed arrays equal those of base.with_scales, bit for bit, for a grid's repeated spring factors and
    for branch-wise factors."""
    case = load_case(case_name)
    problem = Problem(case, load_vehicle())
    rng = np.random.default_rng(5)
    xs = [np.array([s, d]) for s in (0.5, 1.3) for d in rng.uniform(0.4, 2.5, 4)]
    for x in xs + xs:  # the second round comes from the cache
        p = problem.params(x)
        s = case.design.scales(x)
        ref = problem.base.with_scales(spring=s["spring"], damper=s["damper"], ride_height=case.ride_height)
        assert p == ref and p.static_travel == ref.static_travel
        assert p.leg.design_deflection == ref.leg.design_deflection
        for a, b in zip(p.packed(), ref.packed()):
            assert np.array_equal(a, b)
    # a design that varies the damper alone keeps the base spring and its static travel
    from lumped.study.design import Design, DesignVariable

    damper_only = Design((DesignVariable("damper", 0.4, 2.5),), spring=case.spring, damper=case.damper,
                         ride_height=case.ride_height)
    p = problem.params(np.array([1.7]), damper_only)
    ref = problem.base.with_scales(damper=(1.7, 1.7), ride_height=case.ride_height)
    assert p == ref and p.static_travel == ref.static_travel


def test_sweep_columns_are_bit_identical_to_the_full_set_up(monkeypatch):
    """A sweep batch (grid, Sobol and designs too stiff for the step) with the shortcuts gives the columns of the
    full set-up: every model built by base.with_scales and every step checked by the eigenvalues."""
    d = {"schema": "suspopt.sweep/1", "case": "qc_nonlinear_damper", "figures": False,
         "design": {"sampling": "grid", "grid_points": 4,
                    "variables": {"spring": {"lower": 0.05, "upper": 3.0}, "damper": {"lower": 0.3, "upper": 60.0}}},
         "simulation": {"duration_s": 1.5, "transient_cut_s": 0.5}}
    cfg = sweep_from_dict(d, "test")
    specs, _, _ = _specs(cfg)
    xs = cfg.designs()
    fast = sweep_batch({"key": "fast", "spec": specs[0], "x": xs})
    assert "failed" in fast["status"] and "ok" in fast["status"]  # both kinds of design are compared

    def full_params(self, x, design=None):
        s = (design or self.case.design).scales(x)
        return self.base.with_scales(spring=s.get("spring"), damper=s.get("damper"), ride_height=self.case.ride_height)

    monkeypatch.setattr(Problem, "params", full_params)
    monkeypatch.setattr(quarter_car.QuarterCarParams, "certainly_stable", lambda self, dt: False)
    _context("full", specs[0])
    full = sweep_batch({"key": "full", "spec": specs[0], "x": xs})
    assert fast.keys() == full.keys()
    for k in fast:
        if isinstance(fast[k], list):
            assert fast[k] == full[k], k
        else:
            assert np.array_equal(fast[k], full[k], equal_nan=True), k
