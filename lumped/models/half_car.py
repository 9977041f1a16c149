"""Half car of the rear solid axle: body bounce and roll over an axle with bounce and roll (paper Fig. 2,
eq. 5-12), with left and right road inputs.

States, relative to the static equilibrium of the current design::

    STATE = ("z_s", "phi_s", "z_u", "phi_u", "v_s", "omega_s", "v_u", "omega_u")

z in m, phi in rad (positive lifts the left side, ISO 8855 roll about +x with y to the left), rates in
m/s and rad/s. A point of the body at lateral position y moves z_s + y*phi_s (small angles, as eq. 9).

Forces, compression positive (eq. 9-12 in the paper's notation, F_s here = -F_sleft etc.)::

    s_L = s_static + (z_u + y_s phi_u) - (z_s + y_s phi_s)      travel at the left spring seat
    F_L = spring(d0 + s_L) + stops(s_L) + damper(w_L) + k_arb (s_L - s_R)
    w_L = (v_u + y_d omega_u) - (v_s + y_d omega_s)             velocity at the left damper mount
    T_L = k_t (t0 + z_rL - z_u - y_t phi_u) + c_t (...)          tyre force (>= 0 with lift-off)
    m_s a_s     = F_L + F_R - m_s g                               (eq. 5)
    m_u a_u     = T_L + T_R - F_L - F_R - m_u g                   (eq. 6)
    I_s alpha_s = y_s (E_L - E_R) + y_d (D_L - D_R)               (eq. 7; E elastic, D damper parts)
    I_u alpha_u = y_t (T_L - T_R) - [y_s (E_L - E_R) + y_d (D_L - D_R)]     (eq. 8)

The paper uses one track L for springs, dampers and tyres and no anti-roll bar; here the spring seats,
damper mounts and wheels have their own half-tracks y_s, y_d, y_t from the vehicle description and the
rear anti-roll bar acts between body and axle. Setting them equal and k_arb = 0 gives the paper's model.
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
from lumped.vehicle.characteristics import AntiRollBar, SuspensionLeg
from lumped.vehicle.description import GRAVITY, Vehicle

STATE = ("z_s", "phi_s", "z_u", "phi_u", "v_s", "omega_s", "v_u", "omega_u")
INPUTS = ("z_rL", "z_rR", "zd_rL", "zd_rR")
OUTPUTS = ("z_s", "phi_s", "z_u", "phi_u", "a_s", "alpha_s", "a_u", "alpha_u", "travel_L", "travel_R",
           "F_tyre_L", "F_tyre_R")
UNITS = {"z_rL": "m", "z_rR": "m", "zd_rL": "m/s", "zd_rR": "m/s", "z_s": "m", "phi_s": "rad", "z_u": "m",
         "phi_u": "rad", "v_s": "m/s", "omega_s": "rad/s", "v_u": "m/s", "omega_u": "rad/s",
         "a_s": "m/s^2", "alpha_s": "rad/s^2", "a_u": "m/s^2", "alpha_u": "rad/s^2",
         "travel_L": "m", "travel_R": "m", "F_susp_L": "N", "F_susp_R": "N", "F_tyre_L": "N",
         "F_tyre_R": "N", "in_contact_L": "-", "in_contact_R": "-"}


@dataclass(frozen=True)
class HalfCarParams:
    """Half-car parameters: masses kg, inertias kg m^2, half-tracks m, tyre N/m and N s/m."""

    sprung_mass: float
    roll_inertia: float
    axle_mass: float
    axle_roll_inertia: float
    tyre_stiffness: float
    tyre_damping: float
    spring_half_track: float
    damper_half_track: float
    tyre_half_track: float
    leg: SuspensionLeg
    anti_roll_bar: AntiRollBar
    tyre_liftoff: bool = True
    gravity: float = GRAVITY

    def __post_init__(self):
        check_parameters(self, "half car", ("sprung_mass", "roll_inertia", "axle_mass", "axle_roll_inertia",
                                            "tyre_stiffness", "spring_half_track", "damper_half_track",
                                            "tyre_half_track"), ("tyre_damping",))

    @classmethod
    def from_vehicle(cls, vehicle: Vehicle, spring: str = "linear", damper: str = "linear",
                     tyre_liftoff: bool = True, anti_roll_bar: bool = True,
                     load_state: str | None = None) -> HalfCarParams:
        """The rear axle of ``vehicle`` in ``load_state`` (None: the vehicle's own). The body's roll inertia
        is shared between the axles in proportion to their sprung loads (the half car carries the rear
        share), the usual reduction of a full body to an axle model.

        ``vehicle``: the vehicle description; ``spring``, ``damper``: the characteristic variants, "linear" or
        "nonlinear"; ``tyre_liftoff``: whether a tyre may leave the road (no tensile tyre force);
        ``anti_roll_bar``: False drops the rear anti-roll bar (rate 0).
        """
        vehicle = vehicle.with_load_state(load_state)
        m, g = vehicle.mass, vehicle.geometry
        arb = vehicle.rear.anti_roll_bar
        if not anti_roll_bar:
            arb = AntiRollBar(0.0, arb.track)
        return cls(sprung_mass=m.sprung_rear, roll_inertia=m.sprung_roll_inertia * m.sprung_rear / m.sprung,
                   axle_mass=m.unsprung_rear_axle, axle_roll_inertia=m.rear_axle_roll_inertia,
                   tyre_stiffness=vehicle.tyre.vertical_stiffness, tyre_damping=vehicle.tyre.vertical_damping,
                   spring_half_track=0.5 * g.rear_spring_track, damper_half_track=0.5 * g.rear_damper_track,
                   tyre_half_track=0.5 * g.track_rear, leg=vehicle.rear_leg(spring, damper),
                   anti_roll_bar=arb, tyre_liftoff=tyre_liftoff)

    def with_scales(self, spring=None, damper=None, ride_height: str = "preserved") -> HalfCarParams:
        """Scale the spring and/or damper of both sides (eq. 25; the paper keeps both sides identical).
        ``ride_height``: see :meth:`lumped.vehicle.characteristics.SuspensionLeg.with_scales`."""
        scaled = replace(self, leg=self.leg.with_scales(spring=spring, damper=damper, ride_height=ride_height))
        if spring is None and "static_travel" in self.__dict__:
            # the static travel (spring and stops carrying the static load) does not depend on the damper
            scaled.__dict__["static_travel"] = self.static_travel
        return scaled

    @cached_property
    def static_travel(self) -> float:
        """Travel from the design ride height at static equilibrium [m], both sides."""
        return self.leg.static_travel(0.5 * self.sprung_mass * self.gravity)

    @property
    def static_tyre_deflection(self) -> float:
        """[m], each tyre."""
        return 0.5 * (self.sprung_mass + self.axle_mass) * self.gravity / self.tyre_stiffness

    @property
    def arb_rate(self) -> float:
        """[N/m] force at each spring seat per metre of left-right travel difference."""
        return self.anti_roll_bar.roll_stiffness * self.anti_roll_bar.scale / (2.0 * self.spring_half_track) ** 2

    @property
    def is_linear(self) -> bool:
        return self.leg.is_linear

    @cached_property
    def max_stable_dt(self) -> float:
        """Largest stable RK4 step [s] with the stiffest elastic slope over the stop range and the
        largest damper slope over +-3 m/s."""
        k, c = kernels.leg_max_rates(self.leg)
        A, _ = _matrices(self, k, c)
        return RK4_STABILITY_LIMIT / float(np.max(np.abs(np.linalg.eigvals(A))))

    def certainly_stable(self, dt: float) -> bool:
        """True when a cheap bound (:mod:`lumped.models.stability`) proves that RK4 at step ``dt`` [s] is
        within :attr:`max_stable_dt`; False says nothing (the exact check decides).

        ``dt``: the integration step [s].
        """
        key = (self.sprung_mass, self.roll_inertia, self.axle_mass, self.axle_roll_inertia, self.tyre_stiffness,
               self.tyre_damping, self.spring_half_track, self.damper_half_track, self.tyre_half_track,
               self.arb_rate)
        parts = _STABILITY_PARTS.get(key)
        if parts is None:
            parts = _STABILITY_PARTS[key] = stability.affine_parts(lambda k, c: _matrices(self, k, c)[0])
        return stability.certainly_stable(dt, self.leg, parts)

    def packed(self) -> tuple[np.ndarray, np.ndarray]:
        hp = np.array([self.sprung_mass, self.roll_inertia, self.axle_mass, self.axle_roll_inertia,
                       self.tyre_stiffness, self.tyre_damping, 1.0 if self.tyre_liftoff else 0.0,
                       self.spring_half_track, self.damper_half_track, self.tyre_half_track, self.arb_rate,
                       self.static_travel, self.static_tyre_deflection])
        return kernels.pack_leg(self.leg), hp

    def describe(self) -> dict:
        return {"model": "half_car", "sprung_mass": self.sprung_mass, "roll_inertia": self.roll_inertia,
                "axle_mass": self.axle_mass, "axle_roll_inertia": self.axle_roll_inertia,
                "tyre_stiffness": self.tyre_stiffness, "tyre_damping": self.tyre_damping,
                "spring_half_track": self.spring_half_track, "damper_half_track": self.damper_half_track,
                "tyre_half_track": self.tyre_half_track, "arb_roll_stiffness": self.anti_roll_bar.roll_stiffness,
                "tyre_liftoff": self.tyre_liftoff, "static_travel": self.static_travel,
                "leg": self.leg.describe()}


# ------------------------------------------------------------------------------------------------------
# Reference implementation

def _forces(p: HalfCarParams, x, u):
    """Suspension and tyre forces (plain Python reference of eq. 9-12)."""
    zs, ps, zu, pu, vs, ws, vu, wu = x
    zl, zr, zld, zrd = u
    ys, yd, yt = p.spring_half_track, p.damper_half_track, p.tyre_half_track
    s0, t0, kt, ct = p.static_travel, p.static_tyre_deflection, p.tyre_stiffness, p.tyre_damping
    sL = s0 + (zu + ys * pu) - (zs + ys * ps)
    sR = s0 + (zu - ys * pu) - (zs - ys * ps)
    wL = (vu + yd * wu) - (vs + yd * ws)
    wR = (vu - yd * wu) - (vs - yd * ws)
    farb = p.arb_rate * (sL - sR)
    eL = p.leg.elastic_force(sL) + farb
    eR = p.leg.elastic_force(sR) - farb
    dL = p.leg.damper.force(wL)
    dR = p.leg.damper.force(wR)
    tL = kt * (t0 + zl - (zu + yt * pu)) + ct * (zld - (vu + yt * wu))
    tR = kt * (t0 + zr - (zu - yt * pu)) + ct * (zrd - (vu - yt * wu))
    if p.tyre_liftoff:
        tL, tR = max(tL, 0.0), max(tR, 0.0)
    return eL, eR, dL, dR, tL, tR


def rhs(t: float, x, u, p: HalfCarParams) -> np.ndarray:
    """dx/dt of the half car (reference). x = STATE, u = (z_rL, z_rR, zd_rL, zd_rR) [m, m, m/s, m/s].

    ``t``: time [s] (unused: the model is time-invariant; kept for the ``rhs(t, x, u, p)`` form); ``x``: the
    state in the order of ``STATE`` (SI units of each state); ``u``: the road input; ``p``: the half-car
    parameters.
    """
    eL, eR, dL, dR, tL, tR = _forces(p, x, u)
    ys, yd, yt = p.spring_half_track, p.damper_half_track, p.tyre_half_track
    fs0 = p.leg.elastic_force(p.static_travel)
    fz = eL + eR + dL + dR - 2.0 * fs0
    mz = ys * (eL - eR) + yd * (dL - dR)
    tz = tL + tR - 2.0 * p.tyre_stiffness * p.static_tyre_deflection
    tm = yt * (tL - tR)
    return np.array([x[4], x[5], x[6], x[7], fz / p.sprung_mass, mz / p.roll_inertia,
                     (tz - fz) / p.axle_mass, (tm - mz) / p.axle_roll_inertia])


_STABILITY_PARTS: dict[tuple, tuple] = {}  # HalfCarParams.certainly_stable: per set of the model's other parameters


def _matrices(p: HalfCarParams, k: float, c: float):
    """A, B of the linearised half car with spring rate k [N/m] and damper rate c [N s/m] per side.

    With generalised coordinates q = (z_s, phi_s, z_u, phi_u), each element acts along a row vector G
    (its compression is G q) and contributes -G^T F to the generalised forces. What does not depend on the
    two rates is built once per set of the model's other parameters (:func:`_fixed_parts`), and A takes the
    same operations in the same order as built whole."""
    springs, dampers, arb, tyre_k, tyre_c, minv, B = _fixed_parts(p)
    K = k * springs + arb + tyre_k  # as k (gsL gsL^T + gsR gsR^T) + k_arb dg dg^T + k_t (...) built whole
    C = c * dampers + tyre_c
    A = np.zeros((8, 8))
    A[:4, 4:] = np.eye(4)
    A[4:, :4] = -minv @ K
    A[4:, 4:] = -minv @ C
    return A, B


_FIXED_PARTS: dict[tuple, tuple] = {}  # _fixed_parts: per set of the model's parameters other than the two rates


def _fixed_parts(p: HalfCarParams):
    """The parts of :func:`_matrices` that the spring and damper rates do not change, kept per set of the
    other parameters (a landscape's designs share them): the spring seats' and dampers' geometric stiffness
    sums, the anti-roll bar's and the tyres' stiffness and damping matrices, M^-1 and B.

    ``p``: the half-car parameters (masses [kg], inertias [kg m^2], half-tracks [m], tyre and anti-roll-bar
    rates [N/m, N s/m]).
    """
    key = (p.sprung_mass, p.roll_inertia, p.axle_mass, p.axle_roll_inertia, p.tyre_stiffness, p.tyre_damping,
           p.spring_half_track, p.damper_half_track, p.tyre_half_track, p.arb_rate)
    parts = _FIXED_PARTS.get(key)
    if parts is None:
        ys, yd, yt = p.spring_half_track, p.damper_half_track, p.tyre_half_track
        gsL, gsR = np.array([-1.0, -ys, 1.0, ys]), np.array([-1.0, ys, 1.0, -ys])
        gdL, gdR = np.array([-1.0, -yd, 1.0, yd]), np.array([-1.0, yd, 1.0, -yd])
        gtL, gtR = np.array([0.0, 0.0, -1.0, -yt]), np.array([0.0, 0.0, -1.0, yt])  # tyre: z_r + G q
        dg = gsL - gsR
        tyres = np.outer(gtL, gtL) + np.outer(gtR, gtR)
        minv = np.diag(1.0 / np.array([p.sprung_mass, p.roll_inertia, p.axle_mass, p.axle_roll_inertia]))
        Bq = -minv @ np.column_stack([p.tyre_stiffness * gtL, p.tyre_stiffness * gtR,
                                      p.tyre_damping * gtL, p.tyre_damping * gtR])
        B = np.vstack([np.zeros((4, 4)), Bq])
        parts = (np.outer(gsL, gsL) + np.outer(gsR, gsR), np.outer(gdL, gdL) + np.outer(gdR, gdR),
                 p.arb_rate * np.outer(dg, dg), p.tyre_stiffness * tyres, p.tyre_damping * tyres, minv, B)
        for a in parts:
            a.flags.writeable = False
        if len(_FIXED_PARTS) >= 64:
            _FIXED_PARTS.clear()
        _FIXED_PARTS[key] = parts
    return parts


def state_space(p: HalfCarParams) -> StateSpace:
    """State-space form of the linear half car about static equilibrium.

    Inputs (z_rL, z_rR [m], zd_rL, zd_rR [m/s]); outputs z_s [m], phi_s [rad], z_u [m], phi_u [rad],
    a_s [m/s^2], alpha_s [rad/s^2], a_u [m/s^2], alpha_u [rad/s^2], travel_L/R [m] (dynamic part),
    F_tyre_L/R [N] (dynamic part). Valid while the stops are clear and both tyres in contact.

    ``p``: the half-car parameters (a linear spring and damper with symmetric scale factors).
    """
    if not p.is_linear:
        raise ValueError("state_space needs a linear spring and damper with symmetric scale factors")
    k = p.leg.spring.slope(p.leg.design_deflection + p.static_travel)
    c = p.leg.damper.slope(0.0)
    A, B = _matrices(p, k, c)
    ys, yt, kt, ct = p.spring_half_track, p.tyre_half_track, p.tyre_stiffness, p.tyre_damping
    C = np.zeros((12, 8))
    D = np.zeros((12, 4))
    C[:4, :4] = np.eye(4)
    C[4:8] = A[4:]
    D[4:8] = B[4:]
    C[8, :4] = [-1.0, -ys, 1.0, ys]
    C[9, :4] = [-1.0, ys, 1.0, -ys]
    C[10] = [0, 0, -kt, -kt * yt, 0, 0, -ct, -ct * yt]
    C[11] = [0, 0, -kt, kt * yt, 0, 0, -ct, ct * yt]
    D[10] = [kt, 0, ct, 0]
    D[11] = [0, kt, 0, ct]
    return StateSpace(A, B, C, D, states=STATE, inputs=INPUTS, outputs=OUTPUTS)


def natural_frequencies(p: HalfCarParams) -> np.ndarray:
    """Undamped natural frequencies [Hz] (body bounce, body roll, axle hop, axle tramp, sorted) of the
    linearised half car at static equilibrium.

    ``p``: the half-car parameters.
    """
    k = p.leg.elastic_slope(p.static_travel)
    A, _ = _matrices(replace(p, tyre_damping=0.0), k, 0.0)
    w = np.sort(np.abs(np.linalg.eigvals(A).imag))[::2]
    return w / (2 * np.pi)


# ------------------------------------------------------------------------------------------------------
# Simulation

def _check_inputs(left: TrackInput, right: TrackInput):
    if left.dt != right.dt or left.z.size != right.z.size:
        raise ValueError("left and right road inputs must have the same time step and length")


def _info(p: HalfCarParams) -> dict:
    return {"model": "half_car", "static_travel": p.static_travel,
            "static_tyre_force": p.tyre_stiffness * p.static_tyre_deflection}


def _travel(s0: float, zu: np.ndarray, ys: float, pu: np.ndarray, zs: np.ndarray, ps: np.ndarray,
            side) -> np.ndarray:
    """s0 + (zu +- ys pu) - (zs +- ys ps) [m], ``side`` np.add (left) or np.subtract (right), in two arrays
    instead of five temporaries (the same operations in the same order).

    ``s0``: static travel [m]; ``zu``, ``zs``: axle and body bounce [m]; ``ys``: spring half-track [m]; ``pu``,
    ``ps``: axle and body roll [rad].
    """
    a = side(zu, np.multiply(ys, pu))
    b = np.multiply(ys, ps)
    b = side(zs, b, out=b)
    np.add(a, s0, out=a)
    return np.subtract(a, b, out=a)


def _response(p: HalfCarParams, left: TrackInput, right: TrackInput, out: np.ndarray) -> TimeResponse:
    """out: (16, n+1) rows STATE, a_s, alpha_s, a_u, alpha_u, F_susp_L/R, F_tyre_L/R."""
    s0, ys = p.static_travel, p.spring_half_track
    zs, ps, zu, pu = out[0], out[1], out[2], out[3]
    sig = {"z_rL": left.z[::2], "z_rR": right.z[::2], "zd_rL": left.zd[::2], "zd_rR": right.zd[::2]}
    for i, name in enumerate(STATE):
        sig[name] = out[i]
    for i, name in enumerate(("a_s", "alpha_s", "a_u", "alpha_u", "F_susp_L", "F_susp_R", "F_tyre_L",
                              "F_tyre_R")):
        sig[name] = out[8 + i]
    # derived signals on first access (an objective rarely needs them)
    lazy = {"travel_L": lambda: _travel(s0, zu, ys, pu, zs, ps, np.add),
            "travel_R": lambda: _travel(s0, zu, ys, pu, zs, ps, np.subtract),
            "in_contact_L": lambda: (out[14] > 0.0).astype(float),
            "in_contact_R": lambda: (out[15] > 0.0).astype(float)}
    return TimeResponse(left.t, sig, UNITS, _info(p), lazy)


def _output_map(p: HalfCarParams, ss: StateSpace):
    """Cy, Dy, y0 of the 18 recorded rows of a linear design: states, accelerations, F_susp_L/R,
    F_tyre_L/R (totals) and travel_L/R."""
    leg = p.leg
    k = leg.spring.slope(leg.design_deflection + p.static_travel)
    c = leg.damper.slope(0.0)
    ys, yd, ka = p.spring_half_track, p.damper_half_track, p.arb_rate
    gsL, gsR = np.array([-1.0, -ys, 1.0, ys]), np.array([-1.0, ys, 1.0, -ys])
    gdL, gdR = np.array([-1.0, -yd, 1.0, yd]), np.array([-1.0, yd, 1.0, -yd])
    Cy = np.zeros((18, 8))
    Dy = np.zeros((18, 4))
    y0 = np.zeros(18)
    Cy[:8] = np.eye(8)
    Cy[8:12], Dy[8:12] = ss.A[4:], ss.B[4:]
    Cy[12, :4], Cy[12, 4:] = k * gsL + ka * (gsL - gsR), c * gdL
    Cy[13, :4], Cy[13, 4:] = k * gsR - ka * (gsL - gsR), c * gdR
    y0[12:14] = 0.5 * p.sprung_mass * p.gravity
    for row, name in ((14, "F_tyre_L"), (15, "F_tyre_R")):
        Cy[row], Dy[row] = ss.C[ss.output_index(name)], ss.D[ss.output_index(name)]
        y0[row] = p.tyre_stiffness * p.static_tyre_deflection
    Cy[16, :4], Cy[17, :4] = gsL, gsR
    y0[16:18] = p.static_travel
    return Cy, Dy, y0


@lru_cache(maxsize=8)
def _stack(left: TrackInput, right: TrackInput) -> np.ndarray:
    """(4, 2n+1) inputs z_rL, z_rR, zd_rL, zd_rR; cached, as an optimiser reuses one road pair."""
    u = np.vstack([left.z, right.z, left.zd, right.zd])
    u.flags.writeable = False
    return u


def _linear_response(p: HalfCarParams, left: TrackInput, right: TrackInput) -> TimeResponse | None:
    """Linear fast path (RK4-equivalent recurrence; outputs other than travel and tyre forces computed on
    first use); None when a stop engaged or a tyre lifted off, so the caller falls back to RK4."""
    ss = state_space(p)
    Cy, Dy, y0 = _output_map(p, ss)
    U = _stack(left, right)
    rows = [14, 15, 16, 17]
    X, (ftl, ftr, trl, trr) = integrate_linear(ss, U, left.dt, "half car", Cy[rows], Dy[rows], y0[rows],
                                               stable=p.certainly_stable(left.dt))
    U0 = U[:, ::2]
    leg = p.leg
    if (max(trl.max(), trr.max()) > leg.bump_stop.clearance
            or min(trl.min(), trr.min()) < -leg.rebound_stop.clearance):
        return None
    if p.tyre_liftoff and min(ftl.min(), ftr.min()) < 0.0:
        return None
    sig = {"z_rL": U0[0], "z_rR": U0[1], "zd_rL": U0[2], "zd_rR": U0[3]}
    for i, name in enumerate(STATE):
        sig[name] = X[i]
    sig.update(travel_L=trl, travel_R=trr, F_tyre_L=ftl, F_tyre_R=ftr)
    lazy = {name: (lambda row=row: output_rows(Cy, Dy, y0, X, U0, (row,))[0])
            for row, name in enumerate(("a_s", "alpha_s", "a_u", "alpha_u", "F_susp_L", "F_susp_R"), start=8)}
    # both tyres stayed on the road (else the RK4 kernel ran)
    lazy.update(in_contact_L=lambda: np.ones_like(ftl), in_contact_R=lambda: np.ones_like(ftr))
    return TimeResponse(left.t, sig, UNITS, _info(p), lazy)


def simulate(p: HalfCarParams, left: TrackInput, right: TrackInput, x0=None) -> TimeResponse:
    """Simulate the half car over left and right road inputs with RK4 at step ``left.dt``.

    Linear designs run as the equivalent linear recurrence while the stops stay clear and the tyres in
    contact; otherwise the compiled RK4 kernel runs. The response holds the states, a_s [m/s^2],
    alpha_s [rad/s^2] (body roll acceleration), a_u, alpha_u, travel_L/R [m] from the design ride height,
    F_susp_L/R and F_tyre_L/R [N] (totals) and in_contact_L/R. ``phi_s`` is the body roll angle [rad].

    ``p``: the half-car parameters; ``left``, ``right``: road inputs under the left and right wheels (same step
    and length); ``x0``: initial state in the order of ``STATE``, deviations from static equilibrium (SI units
    of each state), None for rest; a given ``x0`` always takes the RK4 kernel.
    """
    _check_inputs(left, right)
    if x0 is None and p.is_linear:
        r = _linear_response(p, left, right)
        if r is not None:
            return r
    return _simulate_rk4(p, left, right, np.zeros(8) if x0 is None else np.asarray(x0, dtype=float))


def _simulate_rk4(p, left, right, x0):
    check_step(p, left.dt, "half car")
    leg, hp = p.packed()
    out = np.empty((16, left.n_steps + 1))
    bad = kernels.half_car_rk4(leg, hp, left.dt, left.z, left.zd, right.z, right.zd, x0, out)
    if bad >= 0:
        raise SimulationError(f"half car simulation diverged at t = {bad * left.dt:.4f} s "
                              "(non-finite state); check the characteristic and the road")
    return _checked(p, _response(p, left, right, out))


def _checked(p: HalfCarParams, r: TimeResponse) -> TimeResponse:
    """``r`` if it passed the plausibility guards (:mod:`lumped.models.guards`), else SimulationError. The
    travels' and the roll's extremes come from one compiled pass over the states; the travel arrays are built
    (and the guards' own check run, for its message) only when a limit is passed."""
    lo_l, hi_l, lo_r, hi_r, roll = kernels.half_car_extremes(p.static_travel, p.spring_half_track, r["z_s"],
                                                             r["phi_s"], r["z_u"], r["phi_u"])
    if not guards.inside(p.leg, (lo_l, lo_r), (hi_l, hi_r), roll):
        guards.check(r.t, [r["travel_L"], r["travel_R"]], p.leg, "half car", roll=r["phi_s"])
    return r


def simulate_rk4(p: HalfCarParams, left: TrackInput, right: TrackInput) -> TimeResponse:
    """Always the compiled nonlinear RK4 kernel (used to check the linear fast path).

    ``p``: the half-car parameters; ``left``, ``right``: road inputs under the left and right wheels (same step
    and length).
    """
    _check_inputs(left, right)
    return _simulate_rk4(p, left, right, np.zeros(8))


def simulate_batch(designs: list[HalfCarParams], left: TrackInput,
                   right: TrackInput, buffer: dict | None = None) -> list[TimeResponse | SimulationError]:
    """Simulate many designs on one road pair; nonlinear ones in parallel (numba prange).

    ``left``, ``right``: road inputs under the left and right wheels (same step and length), shared by all
    ``designs``; ``buffer``: a dict kept between batches to reuse the output array in (the responses are then
    valid until the next batch with it; see :func:`lumped.models.batch.simulate_designs`), or None.
    """
    _check_inputs(left, right)

    def rk4_batch(legs, params, outs, status):
        kernels.half_car_batch(legs, params, left.dt, left.z, left.zd, right.z, right.zd, np.zeros(8),
                               outs, status)

    return simulate_designs(designs, lambda d: _linear_response(d, left, right), rk4_batch,
                            lambda d, out: _checked(d, _response(d, left, right, out)), 16, left.n_steps + 1,
                            left.dt, "half car", buffer)


def simulate_reference(p: HalfCarParams, left: TrackInput, right: TrackInput, rtol: float = 1e-9,
                       atol: float = 1e-12, method: str = "RK45") -> TimeResponse:
    """The same model with ``scipy.integrate.solve_ivp`` and the plain ``rhs`` (reference/baseline).

    ``p``: the half-car parameters; ``left``, ``right``: road inputs (interpolated by cubic Hermite splines of
    height and rate); ``rtol``: relative tolerance of the solver [-]; ``atol``: absolute tolerance of the solver
    [SI units of each state]; ``method``: the ``solve_ivp`` method.
    """
    from scipy.integrate import solve_ivp
    from scipy.interpolate import CubicHermiteSpline

    _check_inputs(left, right)
    th = np.arange(left.z.size) * (0.5 * left.dt)
    zl, zr = CubicHermiteSpline(th, left.z, left.zd), CubicHermiteSpline(th, right.z, right.zd)
    zld, zrd = zl.derivative(), zr.derivative()

    def f(t, x):
        return rhs(t, x, (float(zl(t)), float(zr(t)), float(zld(t)), float(zrd(t))), p)

    sol = solve_ivp(f, (0.0, left.t[-1]), np.zeros(8), method=method, t_eval=left.t, rtol=rtol, atol=atol,
                    max_step=0.5 * left.dt)
    if not sol.success:
        raise SimulationError(f"solve_ivp failed: {sol.message}")
    out = np.empty((16, left.t.size))
    for k, x in enumerate(sol.y.T):
        u = (left.z_out[k], right.z_out[k], left.zd_out[k], right.zd_out[k])
        d = rhs(0.0, x, u, p)
        eL, eR, dL, dR, tL, tR = _forces(p, x, u)
        out[:8, k] = x
        out[8:12, k] = d[4:]
        out[12:, k] = (eL + dL, eR + dR, tL, tR)
    return _response(p, left, right, out)
