"""The landscapes' fast paths against their plain forms, bit for bit (issue 19): the quarter car's own linear
recurrence against the general one, the guards' compiled extremes against the travel arrays, and the linear
path's step check by the stability bound against the exact check."""

import numpy as np
import pytest

from lumped.errors import SimulationError
from lumped.excitation import ISO8608Road, inputs
from lumped.models import guards, half_car, kernels, quarter_car
from lumped.models.statespace import check_dt, integrate_linear, rk4_stable_dt
from lumped.vehicle import load_vehicle


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle()


def bits(a):
    return np.ascontiguousarray(a, dtype=float).view(np.int64)


def _road(vehicle, road_class="C", side="left", duration=4.0):
    road = ISO8608Road(road_class, 15.0 * duration + 20.0, seed=4, track_width=vehicle.geometry.track_rear)
    return inputs.from_road(road, 15.0, duration, 1e-3, side, envelope_length=vehicle.tyre_contact_length("rear"))


def _qc_linear_args(p, road):
    ss = quarter_car.state_space(p)
    Cy, Dy, y0 = quarter_car._output_map(p, ss)
    rows = [7, 8]
    P, Q0, Qh, Q1 = kernels.rk4_matrices(ss.A, ss.B, road.dt)
    U = road.stacked.view()
    U.flags.writeable = False
    return (np.ascontiguousarray(P.T), np.ascontiguousarray(np.hstack([Q0, Qh, Q1]).T),
            np.ascontiguousarray(Cy[rows].T), np.ascontiguousarray(Dy[rows].T), np.ascontiguousarray(y0[rows]), U)


def _both(args, n):
    out = []
    for kernel in (kernels.linear_states_kernel(4, 2, 2), kernels.quarter_car_linear):
        X, Y = np.full((4, n + 1), np.nan), np.full((2, n + 1), np.nan)
        out.append((kernel(*args, X, Y), X, Y))
    return out


@pytest.mark.parametrize("scales", [(1.0, 1.0), (0.5, 2.5), (1.8, 0.3)])
def test_the_quarter_cars_linear_form_gives_the_general_recurrences_bits(vehicle, scales):
    road = _road(vehicle)
    p = quarter_car.QuarterCarParams.from_vehicle(vehicle, "linear", "linear").with_scales(*scales)
    (a, Xa, Ya), (b, Xb, Yb) = _both(_qc_linear_args(p, road), road.n_steps)
    assert a == b == -1
    assert np.array_equal(bits(Xa), bits(Xb)) and np.array_equal(bits(Ya), bits(Yb))


def test_the_quarter_cars_linear_form_stops_where_the_general_one_does(vehicle):
    road = _road(vehicle)
    p = quarter_car.QuarterCarParams.from_vehicle(vehicle, "linear", "linear")
    args = list(_qc_linear_args(p, road))
    args[0] = args[0] * 40.0  # a growing recurrence: the states overflow to inf, then NaN
    (a, Xa, Ya), (b, Xb, Yb) = _both(tuple(args), road.n_steps)
    assert 0 < a == b < road.n_steps
    assert np.array_equal(bits(Xa), bits(Xb)) and np.array_equal(bits(Ya), bits(Yb))


@pytest.mark.parametrize("spring, damper", [("nonlinear", "nonlinear"), ("linear", "nonlinear"),
                                            ("linear", "linear")])
def test_the_guard_extremes_are_those_of_the_travel_arrays(vehicle, spring, damper):
    left, right = _road(vehicle, "D"), _road(vehicle, "D", "right")
    qc = quarter_car.QuarterCarParams.from_vehicle(vehicle, spring, damper).with_scales(0.8, 0.7)
    r = quarter_car.simulate_rk4(qc, left)
    travel = quarter_car._travel(qc.static_travel, r["z_u"], r["z_s"])
    assert np.array_equal(bits(kernels.quarter_car_extremes(qc.static_travel, r["z_u"], r["z_s"])),
                          bits([travel.min(), travel.max()]))
    hc = half_car.HalfCarParams.from_vehicle(vehicle, spring, damper).with_scales(0.8, 0.7)
    r = half_car.simulate_rk4(hc, left, right)
    s0, ys = hc.static_travel, hc.spring_half_track
    tl, tr = (half_car._travel(s0, r["z_u"], ys, r["phi_u"], r["z_s"], r["phi_s"], side)
              for side in (np.add, np.subtract))
    got = kernels.half_car_extremes(s0, ys, r["z_s"], r["phi_s"], r["z_u"], r["phi_u"])
    assert np.array_equal(bits(got), bits([tl.min(), tl.max(), tr.min(), tr.max(), np.abs(r["phi_s"]).max()]))
    assert np.array_equal(bits(r["travel_L"]), bits(tl))  # the lazy travel is still the plain one


def test_a_run_past_a_limit_gets_the_guards_own_message(vehicle):
    left, right = _road(vehicle, "H", duration=6.0), _road(vehicle, "H", "right", duration=6.0)
    p = half_car.HalfCarParams.from_vehicle(vehicle, "linear", "linear")
    leg, hp = p.packed()
    out = np.empty((16, left.n_steps + 1))
    assert kernels.half_car_rk4(leg, hp, left.dt, left.z, left.zd, right.z, right.zd, np.zeros(8), out) < 0
    r = half_car._response(p, left, right, out)
    with pytest.raises(SimulationError) as plain:
        guards.check(r.t, [r["travel_L"], r["travel_R"]], p.leg, "half car", roll=r["phi_s"])
    with pytest.raises(SimulationError) as fast:
        half_car._checked(p, half_car._response(p, left, right, out))
    assert str(fast.value) == str(plain.value) and "implausible" in str(plain.value)
    # a soft quarter car through the bump stop's solid point, in a batch
    qc = quarter_car.QuarterCarParams.from_vehicle(vehicle, "linear", "nonlinear").with_scales(0.4, 0.1)
    road = _road(vehicle, "D")
    (res,) = quarter_car.simulate_batch([qc], road)
    leg, qp = qc.packed()
    out = np.empty((8, road.n_steps + 1))
    kernels.quarter_car_rk4(leg, qp, road.dt, road.z, road.zd, np.zeros(4), out)
    r = quarter_car._response(qc, road, out)
    with pytest.raises(SimulationError) as plain:
        guards.check(r.t, [r["travel"]], qc.leg, "quarter car")
    assert isinstance(res, SimulationError) and str(res) == str(plain.value)


def test_the_linear_step_check_by_the_bound_is_the_exact_checks(vehicle):
    road = _road(vehicle)
    base = quarter_car.QuarterCarParams.from_vehicle(vehicle, "linear", "linear")
    p = base.with_scales(1.2, 1.4)
    assert p.certainly_stable(road.dt)  # the shipped designs are proven at once
    ss = quarter_car.state_space(p)
    Cy, Dy, y0 = quarter_car._output_map(p, ss)
    a = integrate_linear(ss, road.stacked, road.dt, "quarter car", Cy[[7, 8]], Dy[[7, 8]], y0[[7, 8]])
    b = integrate_linear(ss, road.stacked, road.dt, "quarter car", Cy[[7, 8]], Dy[[7, 8]], y0[[7, 8]],
                         stable=True)
    assert all(np.array_equal(bits(u), bits(v)) for u, v in zip(a, b))
    # a damper far too stiff for the step: the bound cannot prove it, and the exact check's message stands
    stiff = base.with_scales(1.0, 400.0)
    assert not stiff.certainly_stable(road.dt)
    with pytest.raises(ValueError) as exact:
        check_dt(road.dt, rk4_stable_dt(quarter_car.state_space(stiff).A), "quarter car")
    with pytest.raises(ValueError) as alone:
        quarter_car.simulate(stiff, road)
    (batch,) = quarter_car.simulate_batch([stiff], road)
    assert str(alone.value) == str(exact.value) == str(batch)
