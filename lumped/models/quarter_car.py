"""Quarter car of the front independent suspension (paper Fig. 1, eq. 1-4).

States (relative to the static equilibrium of the current design, paper step 1b)::

    STATE = ("z_s", "z_u", "v_s", "v_u")   # body and wheel displacement [m], velocity [m/s]

Equations (compression-positive suspension force F_s pushes the body up and the wheel down)::

    m_s a_s = F_s - m_s g                                   (eq. 1 linear, eq. 2 nonlinear damper)
    m_u a_u = F_t - F_s - m_u g                             (eq. 3 linear, eq. 4 nonlinear damper)
    F_s = spring(d0 + s) + stops(s) + damper(ds/dt),   s = s_static + z_u - z_s   (travel from design)
    F_t = k_t (t0 + z_r - z_u) + c_t (dz_r/dt - v_u),  F_t >= 0 when tyre lift-off is modelled

The linear spring/damper case of these equations is exactly the paper's eq. 1 and 3 with
b_s = c, k_s = k, b_u = c_t, k_u = k_t.

``simulate`` runs the compiled RK4 kernel; ``rhs`` is the plain reference used with
``scipy.integrate.solve_ivp`` in tests and the benchmark.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property, lru_cache

import numpy as np

from lumped.errors import SimulationError, check_parameters
from lumped.excitation.inputs import TrackInput
from lumped.models import guards, kernels, stability
from lumped.models.batch import check_step, simulate_designs
from lumped.models.response import TimeResponse
from lumped.models.statespace import RK4_STABILITY_LIMIT, StateSpace, integrate_linear, output_rows
from lumped.vehicle.characteristics import SuspensionLeg
from lumped.vehicle.description import GRAVITY, Vehicle

STATE = ("z_s", "z_u", "v_s", "v_u")
INPUTS = ("z_r", "zd_r")
OUTPUTS = ("z_s", "z_u", "a_s", "a_u", "travel", "F_tyre")
UNITS = {"z_r": "m", "zd_r": "m/s", "z_s": "m", "z_u": "m", "v_s": "m/s", "v_u": "m/s", "a_s": "m/s^2",
         "a_u": "m/s^2", "travel": "m", "travel_velocity": "m/s", "F_susp": "N", "F_tyre": "N",
         "in_contact": "-"}


@dataclass(frozen=True)
class QuarterCarParams:
    """Parameters of the quarter car. Masses in kg, tyre stiffness N/m, tyre damping N s/m."""

    sprung_mass: float
    unsprung_mass: float
    tyre_stiffness: float
    tyre_damping: float
    leg: SuspensionLeg
    tyre_liftoff: bool = True
    gravity: float = GRAVITY

    def __post_init__(self):
        check_parameters(self, "quarter car", ("sprung_mass", "unsprung_mass", "tyre_stiffness"), ("tyre_damping",))

    @classmethod
    def from_vehicle(cls, vehicle: Vehicle, spring: str = "linear", damper: str = "linear",
                     tyre_liftoff: bool = True, load_state: str | None = None) -> QuarterCarParams:
        """One front corner of ``vehicle`` with the chosen spring and damper variants, in ``load_state``
        (None: the vehicle's own). The springs keep the design ride height of the design load state, so
        another state starts from its own static travel (:attr:`static_travel`).

        ``vehicle``: the vehicle description; ``spring``, ``damper``: the characteristic variants, "linear" or
        "nonlinear"; ``tyre_liftoff``: whether the tyre may leave the road (no tensile tyre force).
        """
        vehicle = vehicle.with_load_state(load_state)
        m = vehicle.mass
        return cls(sprung_mass=m.sprung_front_corner, unsprung_mass=m.unsprung_front_corner,
                   tyre_stiffness=vehicle.tyre.vertical_stiffness, tyre_damping=vehicle.tyre.vertical_damping,
                   leg=vehicle.front_leg(spring, damper), tyre_liftoff=tyre_liftoff)

    def with_scales(self, spring=None, damper=None, ride_height: str = "preserved") -> QuarterCarParams:
        """Scale the spring and/or damper (eq. 25); each is a factor or a (compression, extension) pair.
        ``ride_height``: see :meth:`lumped.vehicle.characteristics.SuspensionLeg.with_scales`."""
        scaled = replace(self, leg=self.leg.with_scales(spring=spring, damper=damper, ride_height=ride_height))
        if spring is None and "static_travel" in self.__dict__:
            # the static travel (spring and stops carrying the static load) does not depend on the damper
            scaled.__dict__["static_travel"] = self.static_travel
        return scaled

    @cached_property
    def static_travel(self) -> float:
        """Travel from the design ride height at static equilibrium [m] (0 for the base design)."""
        return self.leg.static_travel(self.sprung_mass * self.gravity)

    @property
    def static_tyre_deflection(self) -> float:
        """[m]"""
        return (self.sprung_mass + self.unsprung_mass) * self.gravity / self.tyre_stiffness

    @property
    def is_linear(self) -> bool:
        return self.leg.is_linear

    @cached_property
    def max_stable_dt(self) -> float:
        """Largest stable RK4 step [s] for this design (see :func:`max_stable_dt`)."""
        return max_stable_dt(self)

    def certainly_stable(self, dt: float) -> bool:
        """True when a cheap bound (:mod:`lumped.models.stability`) proves that RK4 at step ``dt`` [s] is
        within :attr:`max_stable_dt`; False says nothing (the exact check decides).

        ``dt``: the integration step [s].
        """
        parts = _stability_parts(self.sprung_mass, self.unsprung_mass, self.tyre_stiffness, self.tyre_damping)
        return stability.certainly_stable(dt, self.leg, parts)

    def packed(self) -> tuple[np.ndarray, np.ndarray]:
        qp = np.array([self.sprung_mass, self.unsprung_mass, self.tyre_stiffness, self.tyre_damping,
                       1.0 if self.tyre_liftoff else 0.0, self.static_travel, self.static_tyre_deflection])
        return kernels.pack_leg(self.leg), qp

    def describe(self) -> dict:
        return {"model": "quarter_car", "sprung_mass": self.sprung_mass, "unsprung_mass": self.unsprung_mass,
                "tyre_stiffness": self.tyre_stiffness, "tyre_damping": self.tyre_damping,
                "tyre_liftoff": self.tyre_liftoff, "static_travel": self.static_travel,
                "leg": self.leg.describe()}


# ------------------------------------------------------------------------------------------------------
# Reference implementation

def rhs(t: float, x, u, p: QuarterCarParams) -> np.ndarray:
    """dx/dt of the quarter car (reference; plain Python). x = STATE, u = (z_r [m], zd_r [m/s]).

    ``t``: time [s] (unused: the model is time-invariant; kept for the ``rhs(t, x, u, p)`` form); ``p``: the
    quarter-car parameters.
    """
    zs, zu, vs, vu = x
    zr, zrd = u
    ms, mu, kt, ct = p.sprung_mass, p.unsprung_mass, p.tyre_stiffness, p.tyre_damping
    s0, t0 = p.static_travel, p.static_tyre_deflection
    fs0 = p.leg.elastic_force(s0)
    fs = p.leg.force(s0 + zu - zs, vu - vs)
    ft = kt * (t0 + zr - zu) + ct * (zrd - vu)
    if p.tyre_liftoff and ft < 0.0:
        ft = 0.0
    return np.array([vs, vu, (fs - fs0) / ms, (ft - kt * t0 - (fs - fs0)) / mu])


def _matrices(ms, mu, k, c, kt, ct):
    A = np.array([[0.0, 0.0, 1.0, 0.0],
                  [0.0, 0.0, 0.0, 1.0],
                  [-k / ms, k / ms, -c / ms, c / ms],
                  [k / mu, -(k + kt) / mu, c / mu, -(c + ct) / mu]])
    B = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [kt / mu, ct / mu]])
    C = np.vstack([np.eye(4)[:2], A[2:], [[-1.0, 1.0, 0.0, 0.0]], [[0.0, -kt, 0.0, -ct]]])
    D = np.vstack([np.zeros((2, 2)), B[2:], [[0.0, 0.0]], [[kt, ct]]])
    return A, B, C, D


def state_space(p: QuarterCarParams) -> StateSpace:
    """State-space form of the linear quarter car (eq. 1, 3) about static equilibrium.

    Inputs (z_r [m], zd_r [m/s]); outputs z_s, z_u [m], a_s, a_u [m/s^2], travel [m] (dynamic part,
    z_u - z_s), F_tyre [N] (dynamic part). Valid while the stops are not engaged and the tyre is in
    contact. Raises ValueError for a nonlinear spring or damper.

    ``p``: the quarter-car parameters (a linear spring and damper with symmetric scale factors).
    """
    if not p.is_linear:
        raise ValueError("state_space needs a linear spring and damper with symmetric scale factors")
    k = p.leg.spring.slope(p.leg.design_deflection + p.static_travel)
    c = p.leg.damper.slope(0.0)
    return StateSpace(*_matrices(p.sprung_mass, p.unsprung_mass, k, c, p.tyre_stiffness, p.tyre_damping),
                      states=STATE, inputs=INPUTS, outputs=OUTPUTS)


def natural_frequencies(p: QuarterCarParams) -> tuple[float, float]:
    """Undamped body and wheel-hop frequencies [Hz] from the linearised stiffnesses (eigenvalues of the
    undamped system).

    ``p``: the quarter-car parameters.
    """
    k = p.leg.elastic_slope(p.static_travel)
    A, *_ = _matrices(p.sprung_mass, p.unsprung_mass, k, 0.0, p.tyre_stiffness, 0.0)
    w = np.sort(np.abs(np.linalg.eigvals(A).imag))[::2]
    return float(w[0] / (2 * np.pi)), float(w[1] / (2 * np.pi))


def max_stable_dt(p: QuarterCarParams) -> float:
    """Largest time step [s] for which RK4 is stable with margin, using the stiffest elastic slope over
    the stop range and the largest damper slope over +-3 m/s (a conservative linearisation).

    ``p``: the quarter-car parameters.
    """
    k, c = kernels.leg_max_rates(p.leg)
    A, *_ = _matrices(p.sprung_mass, p.unsprung_mass, k, c, p.tyre_stiffness, p.tyre_damping)
    return RK4_STABILITY_LIMIT / float(np.max(np.abs(np.linalg.eigvals(A))))


@lru_cache(maxsize=64)
def _stability_parts(ms: float, mu: float, kt: float, ct: float):
    """:func:`stability.affine_parts` of the linearised quarter car's A in the leg's two rates."""
    return stability.affine_parts(lambda k, c: _matrices(ms, mu, k, c, kt, ct)[0])


# ------------------------------------------------------------------------------------------------------
# Simulation

def _travel(s0: float, zu: np.ndarray, zs: np.ndarray) -> np.ndarray:
    """s0 + zu - zs [m] in one new array (the same operations in the same order: a sweep computes it for every
    design, and each temporary of 20 s at 1 kHz is a fresh 160 kB)."""
    t = np.add(zu, s0)
    return np.subtract(t, zs, out=t)


def _response(p: QuarterCarParams, road: TrackInput, out: np.ndarray) -> TimeResponse:
    """out: (8, n+1) rows z_s, z_u, v_s, v_u, a_s, a_u, F_susp, F_tyre."""
    s0 = p.static_travel
    zs, zu, vs, vu, a_s, a_u, fs, ft = out
    sig = {"z_r": road.z[::2], "zd_r": road.zd[::2], "z_s": zs, "z_u": zu, "v_s": vs, "v_u": vu,
           "a_s": a_s, "a_u": a_u, "F_susp": fs, "F_tyre": ft}
    # derived signals on first access (an objective rarely needs them)
    lazy = {"travel": lambda: _travel(s0, zu, zs), "travel_velocity": lambda: vu - vs,
            "in_contact": lambda: (ft > 0.0).astype(float)}
    return TimeResponse(road.t, sig, UNITS, {"model": "quarter_car", "static_travel": s0,
                                             "static_tyre_force": p.tyre_stiffness * p.static_tyre_deflection},
                        lazy)


def _output_map(p: QuarterCarParams, ss: StateSpace):
    """Cy, Dy, y0 giving the 9 recorded rows (states, accelerations, F_susp, F_tyre, travel) of a linear
    design from its state and input."""
    k = p.leg.spring.slope(p.leg.design_deflection + p.static_travel)
    c = p.leg.damper.slope(0.0)
    Cy = np.zeros((9, 4))
    Dy = np.zeros((9, 2))
    Cy[:4] = np.eye(4)
    Cy[4:6], Dy[4:6] = ss.A[2:], ss.B[2:]
    Cy[6] = [-k, k, -c, c]
    Cy[7], Dy[7] = ss.C[ss.output_index("F_tyre")], ss.D[ss.output_index("F_tyre")]
    Cy[8] = [-1.0, 1.0, 0.0, 0.0]
    y0 = np.zeros(9)
    y0[6] = p.sprung_mass * p.gravity
    y0[7] = p.tyre_stiffness * p.static_tyre_deflection
    y0[8] = p.static_travel
    return Cy, Dy, y0


def _linear_response(p: QuarterCarParams, road: TrackInput) -> TimeResponse | None:
    """Linear fast path: states from the RK4-equivalent recurrence; the travel and tyre force are checked
    at once, the other outputs are computed when first used. Returns None when the run left the linear
    regime (a stop engaged or the tyre lifted off), so the caller falls back to the nonlinear kernel."""
    ss = state_space(p)
    Cy, Dy, y0 = _output_map(p, ss)
    rows = [7, 8]
    X, (ft, travel) = integrate_linear(ss, road.stacked, road.dt, "quarter car", Cy[rows], Dy[rows], y0[rows],
                                       stable=p.certainly_stable(road.dt))
    U0 = road.stacked_out
    leg = p.leg
    if travel.max() > leg.bump_stop.clearance or travel.min() < -leg.rebound_stop.clearance:
        return None
    if p.tyre_liftoff and ft.min() < 0.0:
        return None
    sig = {"z_r": U0[0], "zd_r": U0[1], "z_s": X[0], "z_u": X[1], "v_s": X[2], "v_u": X[3], "travel": travel,
           "F_tyre": ft}
    lazy = {name: (lambda row=row: output_rows(Cy, Dy, y0, X, U0, (row,))[0])
            for name, row in (("a_s", 4), ("a_u", 5), ("F_susp", 6))}
    lazy["travel_velocity"] = lambda: X[3] - X[2]
    lazy["in_contact"] = lambda: np.ones_like(ft)  # the tyre stayed on the road (else the RK4 kernel ran)
    return TimeResponse(road.t, sig, UNITS, {"model": "quarter_car", "static_travel": p.static_travel,
                                             "static_tyre_force": y0[7]}, lazy)


def _run_rk4(p: QuarterCarParams, road: TrackInput, x0) -> TimeResponse:
    check_step(p, road.dt, "quarter car")
    leg, qp = p.packed()
    out = np.empty((8, road.n_steps + 1))
    bad = kernels.quarter_car_rk4(leg, qp, road.dt, road.z, road.zd, np.asarray(x0, dtype=float), out)
    if bad >= 0:
        raise SimulationError(f"quarter car simulation diverged at t = {bad * road.dt:.4f} s "
                              "(non-finite state); check the characteristic and the road")
    return _checked(p, _response(p, road, out))


def _checked(p: QuarterCarParams, r: TimeResponse) -> TimeResponse:
    """``r`` if it passed the plausibility guards (:mod:`lumped.models.guards`), else SimulationError. The
    travel's extremes come from one compiled pass over the states; the travel array is built (and the guards'
    own check run, for its message) only when a limit is passed."""
    lo, hi = kernels.quarter_car_extremes(p.static_travel, r["z_u"], r["z_s"])
    if not guards.inside(p.leg, (lo,), (hi,)):
        guards.check(r.t, [r["travel"]], p.leg, "quarter car")
    return r


def simulate(p: QuarterCarParams, road: TrackInput, x0=None) -> TimeResponse:
    """Simulate the quarter car over a road input with RK4 at step ``road.dt``.

    Linear designs run as the equivalent linear recurrence (same numbers, several times faster) while the
    stops stay clear and the tyre in contact; otherwise, and for nonlinear designs, the compiled RK4
    kernel runs. Returns a :class:`TimeResponse` with z_r, z_s, z_u [m] (from static equilibrium), v_s,
    v_u [m/s], a_s, a_u [m/s^2], travel [m] (from the design ride height), travel_velocity [m/s], F_susp,
    F_tyre [N] (total, including the static load) and in_contact. ``x0`` [m, m, m/s, m/s] starts the run
    away from equilibrium (RK4 kernel). Raises :class:`SimulationError` if the run diverges and ValueError
    if ``road.dt`` is too large for a stable integration.

    ``p``: the quarter-car parameters; ``road``: the road input under the wheel (its ``dt`` is the step).
    """
    if x0 is None and p.is_linear:
        r = _linear_response(p, road)
        if r is not None:
            return r
    return _run_rk4(p, road, np.zeros(4) if x0 is None else x0)


def simulate_rk4(p: QuarterCarParams, road: TrackInput) -> TimeResponse:
    """Always the compiled nonlinear RK4 kernel (used to check the linear fast path).

    ``p``: the quarter-car parameters; ``road``: the road input under the wheel (its ``dt`` is the step).
    """
    return _run_rk4(p, road, np.zeros(4))


def simulate_batch(designs: list[QuarterCarParams], road: TrackInput,
                   buffer: dict | None = None) -> list[TimeResponse | SimulationError]:
    """Simulate many designs on one road, nonlinear ones in parallel (numba prange over the designs).
    A diverged design gives a :class:`SimulationError` in its place rather than stopping the batch.

    ``designs``: the quarter-car parameters; ``road``: the road input under the wheel (its ``dt`` is the step);
    ``buffer``: a dict kept between batches to reuse the output array in (the responses are then valid until
    the next batch with it; see :func:`lumped.models.batch.simulate_designs`), or None.
    """
    def rk4_batch(legs, params, outs, status):
        kernels.quarter_car_batch(legs, params, road.dt, road.z, road.zd, np.zeros(4), outs, status)

    return simulate_designs(designs, lambda d: _linear_response(d, road), rk4_batch,
                            lambda d, out: _checked(d, _response(d, road, out)), 8, road.n_steps + 1, road.dt,
                            "quarter car", buffer)


def simulate_reference(p: QuarterCarParams, road: TrackInput, rtol: float = 1e-9, atol: float = 1e-12,
                       method: str = "RK45") -> TimeResponse:
    """Same model integrated with ``scipy.integrate.solve_ivp`` and the plain ``rhs`` (reference and
    benchmark baseline). The road between half-step samples is interpolated with cubic Hermite splines
    from (z, zd), and the integrator may not step over a sample (max_step = dt/2).

    ``p``: the quarter-car parameters; ``road``: the road input; ``rtol``: relative tolerance of the solver [-];
    ``atol``: absolute tolerance of the solver [m, m, m/s, m/s, per state]; ``method``: the ``solve_ivp``
    method.
    """
    from scipy.integrate import solve_ivp
    from scipy.interpolate import CubicHermiteSpline

    th = np.arange(road.z.size) * (0.5 * road.dt)
    zr = CubicHermiteSpline(th, road.z, road.zd)
    zrd = zr.derivative()

    def f(t, x):
        return rhs(t, x, (float(zr(t)), float(zrd(t))), p)

    sol = solve_ivp(f, (0.0, road.t[-1]), np.zeros(4), method=method, t_eval=road.t, rtol=rtol, atol=atol,
                    max_step=0.5 * road.dt)
    if not sol.success:
        raise SimulationError(f"solve_ivp failed: {sol.message}")
    out = np.empty((8, road.t.size))
    s0, t0 = p.static_travel, p.static_tyre_deflection
    for k, (t, x) in enumerate(zip(road.t, sol.y.T)):
        zs, zu, vs, vu = x
        d = rhs(t, x, (road.z_out[k], road.zd_out[k]), p)
        fs = p.leg.force(s0 + zu - zs, vu - vs)
        ft = p.tyre_stiffness * (t0 + road.z_out[k] - zu) + p.tyre_damping * (road.zd_out[k] - vu)
        if p.tyre_liftoff:
            ft = max(ft, 0.0)
        out[:, k] = (zs, zu, vs, vu, d[2], d[3], fs, ft)
    return _response(p, road, out)
