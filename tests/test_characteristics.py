"""Characteristics: force laws, eq. 25 scaling, the eq. 26 fit, and the compiled evaluation."""

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.interpolate import PchipInterpolator

from lumped.errors import FitError
from lumped.models import kernels
from lumped.vehicle.characteristics import (
    AntiRollBar,
    BumpStop,
    ExpBranch,
    ExpDamper,
    Linear,
    ReboundStop,
    SuspensionLeg,
    Table,
    ZeroCharacteristic,
    fit_exp_damper,
)


def test_linear_and_scaling():
    k = Linear(20000.0)
    assert k.force(0.01) == pytest.approx(200.0)
    s = k.with_scale(1.5)
    assert s.force(0.01) == pytest.approx(300.0) and s.force(-0.01) == pytest.approx(-300.0)
    a = k.with_scale(1.5, 0.5)
    assert a.force(0.01) == pytest.approx(300.0) and a.force(-0.01) == pytest.approx(-100.0)
    assert not a.is_linear and s.is_linear
    # scale factors are absolute, relative to the base shape (eq. 25)
    assert s.with_scale(0.9).force(0.01) == pytest.approx(180.0)
    with pytest.raises(ValueError, match="positive"):
        k.with_scale(0.0)
    with pytest.raises(ValueError, match="positive"):
        k.with_scale(float("nan"))


def test_table_is_monotone_pchip_with_linear_extrapolation():
    x = np.array([0.0, 0.05, 0.1, 0.2, 0.3])
    f = np.array([0.0, 900.0, 2000.0, 5000.0, 9000.0])
    t = Table(tuple(x), tuple(f))
    xs = np.linspace(0.0, 0.3, 301)
    np.testing.assert_allclose(t.force_array(xs), PchipInterpolator(x, f)(xs), rtol=1e-12, atol=1e-9)
    d_end = PchipInterpolator(x, f).derivative()(0.3)
    assert t.force(0.4) == pytest.approx(9000.0 + d_end * 0.1)
    assert np.all(np.diff(t.force_array(np.linspace(-0.1, 0.5, 601))) >= 0.0)
    # slope is the derivative of force
    h = 1e-7
    for xi in (0.02, 0.12, 0.27):
        assert t.slope(xi) == pytest.approx((t.force(xi + h) - t.force(xi - h)) / (2 * h), rel=1e-5)


@pytest.mark.parametrize("x, f, msg", [
    ((0.0, 0.1, 0.1), (0.0, 1.0, 2.0), "strictly increasing"),
    ((0.0, 0.1, 0.2), (0.0, 2.0, 1.0), "monotone"),
    ((0.0, 0.1), (0.0, float("nan")), "NaN"),
    ((0.0,), (0.0,), "at least 2"),
])
def test_bad_tables(x, f, msg):
    with pytest.raises(ValueError, match=msg):
        Table(x, f)


def test_asymmetric_scaling_needs_zero_force_at_origin():
    t = Table((0.1, 0.2), (1500.0, 2000.0))  # extrapolates to F(0) = 1000 N
    with pytest.raises(ValueError, match="F\\(0\\) = 0"):
        t.with_scale(1.2, 0.8)


def _synthetic_damper():
    comp = ExpBranch(A=1100.0, k=0.6, B=1300.0, q=-5.0)
    ext = ExpBranch(A=2700.0, k=-5.0, B=2300.0, q=0.45)
    return ExpDamper(comp, ext, v_min=-1.5, v_max=1.5)


def test_fit_recovers_known_coefficients():
    true = _synthetic_damper()
    v = np.concatenate([np.linspace(-1.5, -0.02, 25), [0.0], np.linspace(0.02, 1.5, 25)])
    f = np.array([true.force(x) for x in v])
    fit = fit_exp_damper(v, f)
    assert fit.fit.relative_rms < 1e-6
    for got, want in ((fit.compression, true.compression), (fit.extension, true.extension)):
        want = want.canonical()  # the two exponential terms are interchangeable
        for name in ("A", "k", "B", "q"):
            assert getattr(got, name) == pytest.approx(getattr(want, name), rel=1e-3), name


def test_fit_rejects_a_bad_fit():
    v = np.array([-1.0, -0.5, -0.3, -0.1, 0.0, 0.1, 0.3, 0.5, 1.0])
    f = np.array([-1000.0, -990.0, -10.0, -5.0, 0.0, 5.0, 10.0, 990.0, 1000.0])  # a staircase
    with pytest.raises(FitError, match="residual|monotone"):
        fit_exp_damper(v, f)
    with pytest.raises(FitError, match="at least 4"):
        fit_exp_damper(v[2:7], f[2:7])


def test_exp_damper_extrapolates_linearly_beyond_data():
    d = _synthetic_damper()
    s = d.slope(1.5)
    assert d.force(2.5) == pytest.approx(d.force(1.5) + s * 1.0)
    assert d.force(-2.5) == pytest.approx(d.force(-1.5) + d.slope(-1.5) * (-1.0))


def _all_characteristics(vehicle):
    yield Linear(31000.0)
    yield Linear(2000.0).with_scale(1.3, 0.7)
    yield ZeroCharacteristic()
    yield vehicle.rear.spring_nonlinear
    yield vehicle.rear.spring_nonlinear.with_scale(1.4, 0.6)
    yield vehicle.front.damper_nonlinear
    yield vehicle.front.damper_nonlinear.with_scale(0.8, 1.25)
    yield vehicle.rear.bump_stop.shape
    yield Table((0.0, 0.05, 0.1, 0.15, 0.2), (0.0, 900.0, 2000.0, 3500.0, 6000.0))  # uniform: direct index
    yield Table((0.0, 0.03, 0.1, 0.22), (0.0, 500.0, 2000.0, 6000.0))  # non-uniform: bisection


def test_compiled_evaluation_matches_python(vehicle):
    rng = np.random.default_rng(1)
    for c in _all_characteristics(vehicle):
        knots = np.asarray(getattr(c, "x", ()))
        x = np.concatenate([rng.uniform(-0.4, 0.4, 500), rng.uniform(-3.0, 3.0, 500), [0.0, -0.0], knots,
                            np.nextafter(knots, -np.inf), np.nextafter(knots, np.inf)])
        want = np.array([c.force(float(xi)) for xi in x])
        got = kernels.packed_force_array(kernels.pack(c), x)
        if isinstance(c, ExpDamper):
            # compiled form is a 256-interval cubic Hermite table of the exact branches (ExpDamper.pack):
            # within 1e-6 of the largest force, measured 2e-7
            np.testing.assert_allclose(got, want, rtol=0.0, atol=1e-6 * np.max(np.abs(want)))
        else:
            np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-9)


def test_compiled_evaluation_of_non_finite_arguments(vehicle):
    """A NaN argument (a diverging run) gives NaN, not a look-up at a meaningless cell index (the kernels
    load without bounds checks); infinite arguments take the linear continuation, as in Python."""
    for c in _all_characteristics(vehicle):
        got = kernels.packed_force_array(kernels.pack(c), np.array([np.nan, np.inf, -np.inf]))
        assert np.isnan(got[0]) or isinstance(c, ZeroCharacteristic), c  # an absent element: 0 N
        want = [c.force(math.inf), c.force(-math.inf)]
        np.testing.assert_array_equal(got[1:], want)


def test_leg_compiled_matches_python(vehicle):
    rng = np.random.default_rng(2)
    for leg in (vehicle.front_leg("nonlinear", "nonlinear").with_scales(1.2, (0.9, 1.1)),
                vehicle.rear_leg("nonlinear", "nonlinear"), vehicle.rear_leg()):
        s = rng.uniform(-0.15, 0.15, 2000)  # reaches both stops
        w = rng.uniform(-2.0, 2.0, 2000)
        want = np.array([leg.force(a, b) for a, b in zip(s, w)])
        tol = 1e-6 * np.max(np.abs(want)) if isinstance(leg.damper, ExpDamper) else 1e-8
        np.testing.assert_allclose(kernels.leg_force_array(kernels.pack_leg(leg), s, w), want, rtol=1e-12, atol=tol)


def test_stops_and_bar():
    shape = Linear(1e5)
    b = BumpStop(0.05, shape)
    r = ReboundStop(0.08, shape)
    assert b.force(0.04) == 0.0 and b.force(0.06) == pytest.approx(1000.0)
    assert r.force(-0.07) == 0.0 and r.force(-0.09) == pytest.approx(-1000.0)
    bar = AntiRollBar(9000.0, 1.1)
    # moment of the force pair about the centre equals K * relative roll
    phi = 0.01
    d = 1.1 * phi
    assert bar.force(d) * 1.1 == pytest.approx(9000.0 * phi)
    leg = SuspensionLeg(Linear(30000.0), Linear(2000.0), b, r, design_deflection=0.1)
    assert leg.force(0.06, 0.1) == pytest.approx(30000.0 * 0.16 + 1000.0 + 200.0)
    with pytest.raises(ValueError, match="clearance"):
        BumpStop(-0.01, shape)


def test_hermite_cells_are_the_hermite_cubic():
    """The per-cell power-basis coefficients the kernels evaluate give the cubic Hermite interpolant: the
    knot values and slopes at both ends of every cell, and the basis-function form inside."""
    rng = np.random.default_rng(3)
    x = np.cumsum(rng.uniform(0.01, 0.05, 12))
    f = np.cumsum(rng.uniform(0.0, 500.0, 12))
    d = rng.uniform(0.0, 2.0e4, 12)
    h = np.diff(x)
    c = kernels.hermite_cells(f, d, h).reshape(-1, 4)
    assert c.shape == (11, 4)
    np.testing.assert_allclose(c.sum(axis=1), f[1:], rtol=1e-13)  # F(t=1)
    np.testing.assert_allclose(c[:, 0], f[:-1], rtol=0.0)  # F(t=0)
    np.testing.assert_allclose((c[:, 1] + 2 * c[:, 2] + 3 * c[:, 3]) / h, d[1:], rtol=1e-11)  # F'(t=1)
    np.testing.assert_allclose(c[:, 1] / h, d[:-1], rtol=1e-13)  # F'(t=0)
    t = rng.uniform(0.0, 1.0, 11)
    t2, t3 = t * t, t * t * t
    basis = ((2 * t3 - 3 * t2 + 1) * f[:-1] + (t3 - 2 * t2 + t) * h * d[:-1] + (-2 * t3 + 3 * t2) * f[1:]
             + (t3 - t2) * h * d[1:])
    np.testing.assert_allclose(c[:, 0] + t * c[:, 1] + t2 * c[:, 2] + t3 * c[:, 3], basis, rtol=1e-12)


# --- the disk cache of the damper fits (every process of a job loads the vehicle and fitted its dampers)

def _curve(scale: float = 1.0):
    true = _synthetic_damper()
    v = np.concatenate([np.linspace(-1.5, -0.02, 12), [0.0], np.linspace(0.02, 1.5, 12)])
    return v, np.array([scale * true.force(x) for x in v])


@pytest.fixture
def fit_cache(tmp_path, monkeypatch):
    """An empty fit cache folder, the in-process cache cleared, and a count of the branch fits made."""
    from lumped.vehicle import characteristics

    monkeypatch.setenv("SUSPOPT_CACHE_DIR", str(tmp_path))
    characteristics._fit_branches.cache_clear()
    calls = []
    real = characteristics._fit_branch
    monkeypatch.setattr(characteristics, "_fit_branch", lambda v, f: calls.append(1) or real(v, f))
    yield tmp_path / "fits", calls
    characteristics._fit_branches.cache_clear()


def _same_bits(a: ExpDamper, b: ExpDamper) -> bool:
    return all(getattr(getattr(a, s), n).hex() == getattr(getattr(b, s), n).hex()
               for s in ("compression", "extension") for n in ("A", "k", "B", "q")) \
        and (a.v_min, a.v_max) == (b.v_min, b.v_max) and a.fit == b.fit


def test_the_disk_cache_of_a_fit_gives_the_same_bits_without_fitting(fit_cache):
    from lumped.vehicle import characteristics

    folder, calls = fit_cache
    v, f = _curve()
    fitted = fit_exp_damper(v, f, disk_cache=True)  # a miss: fitted and kept
    assert len(calls) == 2 and len(list(folder.glob("*.json"))) == 1
    characteristics._fit_branches.cache_clear()  # as a new process would
    cached = fit_exp_damper(v, f, disk_cache=True)
    assert len(calls) == 2  # a hit: no fit
    assert _same_bits(cached, fitted) and cached == fitted
    assert _same_bits(fitted, fit_exp_damper(v, f))  # the same as without the cache (in-process cache cleared)


def test_a_corrupt_or_foreign_fit_cache_entry_is_fitted_again(fit_cache):
    import json

    from lumped.vehicle import characteristics

    folder, calls = fit_cache
    v, f = _curve()
    fitted = fit_exp_damper(v, f, disk_cache=True)
    [entry] = folder.glob("*.json")
    good = entry.read_text()
    doc = json.loads(good)
    doc["force"][3] = (2.0 * float.fromhex(doc["force"][3])).hex()  # an entry for another curve
    for bad in (good[: len(good) // 2], json.dumps(doc),
                json.dumps({**json.loads(good), "compression": {"A": "0x1p0"}})):
        entry.write_text(bad)
        characteristics._fit_branches.cache_clear()
        n = len(calls)
        again = fit_exp_damper(v, f, disk_cache=True)
        assert len(calls) == n + 2 and _same_bits(again, fitted)
        assert entry.read_text() == good  # rewritten whole
    entry.write_text(good)


def test_a_changed_curve_is_a_miss_of_the_fit_cache(fit_cache):
    from lumped.vehicle import characteristics

    folder, calls = fit_cache
    v, f = _curve()
    fit_exp_damper(v, f, disk_cache=True)
    characteristics._fit_branches.cache_clear()
    f2 = f.copy()
    f2[-1] = np.nextafter(f2[-1], np.inf)  # one bit of one point
    other = fit_exp_damper(v, f2, disk_cache=True)
    assert len(calls) == 4 and len(list(folder.glob("*.json"))) == 2
    characteristics._fit_branches.cache_clear()
    assert _same_bits(fit_exp_damper(v, f2, disk_cache=True), other) and len(calls) == 4


def test_the_fit_cache_key_follows_the_fit_code(fit_cache, monkeypatch, tmp_path):
    from lumped.vehicle import characteristics

    v, f = _curve()
    key = characteristics._fit_cache_file(tuple(v.tolist()), tuple(f.tolist()))
    changed = tmp_path / "characteristics.py"
    changed.write_text(Path(characteristics.__file__).read_text() + "\n# changed\n")
    monkeypatch.setattr(characteristics, "__file__", str(changed))
    assert characteristics._fit_cache_file(tuple(v.tolist()), tuple(f.tolist())) != key


def test_the_vehicle_loader_keeps_its_damper_fits_on_disk(fit_cache):
    from lumped.vehicle.description import load_vehicle

    folder, calls = fit_cache
    first = load_vehicle()
    assert calls and list(folder.glob("*.json"))
    from lumped.vehicle import characteristics

    characteristics._fit_branches.cache_clear()
    n = len(calls)
    again = load_vehicle()
    assert len(calls) == n
    for axle in ("front", "rear"):
        a, b = getattr(again, axle), getattr(first, axle)
        assert _same_bits(a.damper_nonlinear, b.damper_nonlinear) and a.damper == b.damper
