"""Ride on the full car: body accelerations at the seat and the axle lines, ISO 2631-1 at the seat, tyre
loads, transfer functions, and the check that a heightfield can carry a road at a speed.

The lumped models optimise ride at points the full car also has -- the front quarter car's body is the body
above the front-left wheel, the rear half car's bounce the body on the rear axle line -- and a driver sits
at a third point, the seat of the vehicle description (``[seat]``). The accelerations of these body points
come from the recorded body pose (position and quaternion of the sprung CG): the point's world position
p = r_cg + R r_P, differentiated twice by central differences at the sample rate (gain sinc^2, 0.99 at
20 Hz for 500 Hz samples), expressed in the body axes. They are kinematic accelerations (gravity not
included), as the lumped models' a_s is; a seat accelerometer would also read g sin(pitch) fore-aft, which
the Wd weighting largely removes (pitch stays below a degree on these roads). Every metric is computed by
lumped's evaluation code (:func:`lumped.evaluation.iso2631.evaluate`, :func:`~lumped.evaluation.iso2631.
vibration_total_value`, :func:`~lumped.evaluation.ride_metrics.dynamic_load_coefficient`,
:func:`~lumped.evaluation.ride_metrics.tyre_force_change`, :func:`lumped.evaluation.frf.estimate_frf`), on
the same stretch of road the lumped case evaluates: each point while it is over road distances
[v t_cut, v T].
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from fullcar_bullet.model import VanGeometry, static_wheel_loads
from fullcar_bullet.tyre import MagicFormulaTyre
from lumped.errors import SuspoptError
from lumped.evaluation import iso2631
from lumped.evaluation.frf import FrequencyResponse, estimate_frf
from lumped.evaluation.ride_metrics import dynamic_load_coefficient, tyre_force_change
from lumped.models import half_car
from lumped.vehicle.description import Seat, Vehicle, seat_problem

WHEELS = ("FL", "FR", "RL", "RR")
# The heightfield may misplace the tyre load by at most this fraction of the static wheel load (r.m.s.)
# before it stops representing the road: 5 % is the size of the differences between the fidelities that
# the cross-fidelity report has to resolve.
RESOLUTION_TOLERANCE = 0.05
FRF_SEGMENT = 4.0  # s per Welch segment of the transfer-function estimates (0.25 Hz resolution)


class RoadResolutionError(SuspoptError, ValueError):
    """The heightfield's grid is too coarse for the road at the run's speed."""


class SeatError(SuspoptError, ValueError):
    """A seat position outside the vehicle's body."""


# ------------------------------------------------------------------------------------------------------
# Can the heightfield carry the road?


def heightfield_load_error(road, speed: float, dx: float, vehicle: Vehicle, s0: float, s1: float,
                           envelope_length: float = 0.0) -> float:
    """R.m.s. tyre-load error [N] that the heightfield's linear interpolation between grid points ``dx``
    [m] apart adds to ``road`` over road distances ``s0`` [m] to ``s1`` [m], at ``speed`` [m/s], worst track;
    ``vehicle`` gives the tyre and the wheel.

    The height error e(s) (grid road minus road, computed on a grid 8 times finer) is averaged over the
    tyre's ``envelope_length`` [m] (the rays spread over the contact patch) and turned into a tyre-load
    error by the wheel on its tyre: F/e = k_t r^2 / (1 - r^2 + 2 j zeta r) with r = f / f_hop, f = v n,
    f_hop the wheel-hop frequency of the front corner (tyre and suspension rates). Below the wheel hop the
    wheel follows the error and the load hardly changes; above it the tyre is squeezed by the full error.
    So a rougher class (larger errors) and a higher speed (errors at higher frequencies) both make it worse.
    """
    if not (math.isfinite(speed) and speed > 0.0):
        raise ValueError(f"speed must be a positive number of m/s, got {speed!r}")
    kt = vehicle.tyre.vertical_stiffness
    mu = vehicle.mass.unsprung_front_corner
    ks = getattr(vehicle.front_leg("linear").spring, "coefficient", 0.0)  # the linear variant's wheel rate
    args = (road, float(speed), float(dx), float(kt), float(mu), float(ks), float(s0), float(s1),
            float(envelope_length))
    try:  # the same road, speed, grid and wheel give the same error: computed once per process
        return _load_error(*args)
    except TypeError:  # a road that cannot be a dictionary key
        return _load_error.__wrapped__(*args)


@lru_cache(maxsize=4)
def _load_error(road, speed, dx, kt, mu, ks, s0, s1, envelope_length):
    """:func:`heightfield_load_error` [N] with the wheel as the tyre rate ``kt`` [N/m], the unsprung mass ``mu``
    [kg] and the wheel rate ``ks`` [N/m]; the other arguments as there."""
    fine = dx / 8.0
    s = np.arange(s0, s1, fine)
    if s.size < 64:
        raise ValueError(f"the stretch {s0:g}-{s1:g} m is too short to check the heightfield")
    grid = s0 + dx * np.arange(int(math.ceil((s1 - s0) / dx)) + 2)
    w_hop = math.sqrt((kt + ks) / mu)
    zeta = 0.3  # the damper's share at the wheel hop, typical of passive suspensions (bounds the peak only)
    worst = 0.0
    n = np.fft.rfftfreq(s.size, fine)  # cycles/m
    r = 2.0 * math.pi * speed * n / w_hop
    gain = kt * r * r / (1.0 - r * r + 2j * zeta * r)
    if envelope_length > 0.0:
        gain = gain * np.sinc(n * envelope_length)
    for track in ("left", "right"):
        z = np.asarray(road.height(s, track), dtype=float)
        zg = np.interp(s, grid, np.asarray(road.height(grid, track), dtype=float))
        e = np.fft.rfft(zg - z)
        f = np.fft.irfft(e * gain, s.size)
        worst = max(worst, float(np.sqrt(np.mean(f * f))))
    return worst


def check_heightfield_resolution(road, speed: float, dx: float, vehicle: Vehicle, s0: float, s1: float,
                                 envelope_length: float = 0.0, where: str = "") -> float:
    """Raise :class:`RoadResolutionError` when the heightfield with grid spacing ``dx`` [m] misplaces the
    tyre load by more than RESOLUTION_TOLERANCE of the smallest static wheel load on ``road`` between road
    distances ``s0`` [m] and ``s1`` [m] at ``speed`` [m/s] (see :func:`heightfield_load_error`; ``vehicle``
    gives the tyre and wheel, ``envelope_length`` [m] the ray spread, ``where`` names the source in the
    message); return the relative error [-] otherwise."""
    err = heightfield_load_error(road, speed, dx, vehicle, s0, s1, envelope_length)
    static = min(static_wheel_loads(vehicle))
    rel = err / static
    if rel > RESOLUTION_TOLERANCE:
        cls = getattr(road, "road_class", None)
        what = f"ISO 8608 class {cls} road" if cls else f"road {getattr(road, 'name', '')!r}"
        raise RoadResolutionError(
            f"{where + ': ' if where else ''}the heightfield grid (road_dx_m = {dx:g} m) cannot represent the "
            f"{what} at {speed:g} m/s ({speed * 3.6:.0f} km/h): its linear interpolation between grid points "
            f"would change the tyre loads by {err:.0f} N r.m.s., {100 * rel:.1f} % of the static wheel load "
            f"(limit {100 * RESOLUTION_TOLERANCE:g} %); use a finer [simulation] road_dx_m, a smoother class or "
            "a lower speed")
    return rel


# ------------------------------------------------------------------------------------------------------
# Measuring points and their accelerations


@dataclass(frozen=True)
class RidePoints:
    """Body points in the body axes about the sprung CG [m] (x forward, y left, z up): the seat, the body
    above the front-left wheel (the quarter car's body), the front and rear axle lines on the centre line
    (the rear one is the half car's body bounce point); ``seat`` is the seat they were made from."""

    seat: tuple[float, float, float]
    front_left: tuple[float, float, float]
    front_axle: tuple[float, float, float]
    rear_axle: tuple[float, float, float]
    seat_position: Seat

    def items(self):
        """(name, point) pairs of the measuring points."""
        return (("seat", self.seat), ("front_left", self.front_left), ("front_axle", self.front_axle),
                ("rear_axle", self.rear_axle))


def ride_points(vehicle: Vehicle, seat: Seat | None = None) -> RidePoints:
    """The measuring points of ``vehicle`` in its load state, with ``seat`` (default: the vehicle
    description's seat; positions [m]); a seat outside the body is a :class:`SeatError`."""
    seat = vehicle.seat if seat is None else seat
    problem = seat_problem(seat, vehicle.geometry)
    if problem is not None:
        raise SeatError(f"seat position: {problem}")
    geo = VanGeometry.from_vehicle(vehicle)
    a = geo.front.x  # front axle ahead of the sprung CG
    h = geo.cg_height
    l = vehicle.geometry.wheelbase
    return RidePoints(seat=(a - seat.x, seat.y, seat.height - h),
                      front_left=(a, 0.5 * vehicle.geometry.track_front, 0.0), front_axle=(a, 0.0, 0.0),
                      rear_axle=(a - l, 0.0, 0.0), seat_position=seat)


def _rotations(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (n, 3, 3) of quaternions (n, 4) x, y, z, w."""
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], -2)


def point_positions(body_pose, point, rotations=None) -> np.ndarray:
    """World positions (n, 3) [m] of the body point ``point`` (body axes about the sprung CG [m]) in the
    body poses ``body_pose`` (n, 7) (CG position [m] and quaternion x, y, z, w); ``rotations`` are the
    poses' rotation matrices if already at hand."""
    pose = np.asarray(body_pose, float)
    rot = _rotations(pose[:, 3:]) if rotations is None else rotations
    return pose[:, :3] + rot @ np.asarray(point, float)


def point_accelerations(t, body_pose, point, rotations=None) -> np.ndarray:
    """Acceleration (n, 3) [m/s^2] in the body axes of the body point ``point`` (body axes about the
    sprung CG [m]) from sample times ``t`` [s] (uniform) and the body poses ``body_pose`` (n, 7) (CG
    position [m] and quaternion x, y, z, w); see the module docstring. The first and last samples repeat
    their neighbours. ``rotations`` are the poses' rotation matrices if already at hand."""
    t = np.asarray(t, float)
    pose = np.asarray(body_pose, float)
    if t.size < 3:
        raise ValueError("need at least 3 samples to differentiate twice")
    h = float(np.mean(np.diff(t)))
    rot = _rotations(pose[:, 3:]) if rotations is None else rotations
    p = point_positions(pose, point, rot)
    a = np.empty_like(p)
    a[1:-1] = (p[2:] - 2.0 * p[1:-1] + p[:-2]) / (h * h)
    a[0], a[-1] = a[1], a[-2]
    return np.einsum("nji,nj->ni", rot, a)  # R^T a


# ------------------------------------------------------------------------------------------------------
# Evaluation


@dataclass(frozen=True)
class RideStretch:
    """The evaluated stretch: the road starts at world x = ``x_road`` [m]; distances ``s0`` to ``s1`` [m]
    along it are evaluated (the lumped case's speed x transient cut and speed x duration)."""

    x_road: float
    s0: float
    s1: float

    def window(self, x_cg: np.ndarray, ahead: float) -> np.ndarray:
        """Mask of the samples where a point ``ahead`` [m] of the CG (CG world x ``x_cg`` [m]) is over the
        stretch."""
        s = np.asarray(x_cg) + ahead - self.x_road
        return (s >= self.s0) & (s <= self.s1)


def _channel(a: np.ndarray, fs: float, w: np.ndarray, kind: str) -> iso2631.ChannelEvaluation:
    """ISO 2631-1 evaluation of ``a`` [m/s^2] in the window ``w`` (weighted from the start of the record,
    as the lumped metrics are, so the filters' start-up falls before the window)."""
    idx = np.flatnonzero(w)
    if idx.size < int(2 * fs):
        raise ValueError("the evaluated stretch lasts less than 2 s at this point; lengthen ride.duration_s")
    if np.max(np.abs(a[idx])) < 1e-6:  # an axis the road does not excite (lateral on a symmetric road)
        return iso2631.ChannelEvaluation(kind=kind, fs=fs, tau=1.0, duration=idx.size / fs, a_w=0.0, mtvv=0.0,
                                         vdv=0.0, crest_factor=0.0, mtvv_ratio=0.0, vdv_ratio=0.0,
                                         additional_methods_needed=False, reasons=())
    return iso2631.evaluate(a[: idx[-1] + 1], fs, kind, t_cut=idx[0] / fs)


def evaluate_ride(record, vehicle: Vehicle, stretch: RideStretch, seat: Seat | None = None) -> dict:
    """Ride metrics of a ride run (scalars; SI units, radians) from its ``record``, for ``vehicle`` in the
    run's load state, over ``stretch``, with the seat ``seat`` (default the vehicle's; positions [m]).

    Keys: ``seat_a_wx``, ``seat_a_wy`` (Wd), ``seat_a_wz`` (Wk) [m/s^2], their ``_vdv`` [m/s^1.75] and
    ``_mtvv`` [m/s^2], ``seat_a_v`` (vibration total value with the seat-surface comfort factors 1, 1, 1)
    and ``seat_a_v_health`` (1.4, 1.4, 1) [m/s^2], ``seat_vdv_total`` (the axes' VDVs combined with the
    comfort factors, 4th-power sum) [m/s^1.75], ``seat_crest_factor_z`` [-], ``seat_comfort`` (ISO 2631-1
    Annex C for seat_a_v), ``seat_additional_methods`` (clause 6.3.3); Wk r.m.s. ``a_w_front_left``,
    ``a_w_front_axle``, ``a_w_rear_axle`` [m/s^2] and their ``vdv_`` [m/s^1.75]; r.m.s. ``pitch_rms`` and
    ``roll_rms`` [rad] (about the stretch's mean); per wheel ``dlc_FL`` ... (dynamic load coefficient
    [-]) and ``tfc_FL`` ... (tyre force change max - min [N]) while that axle is over the stretch; the
    seat position ``seat_x`` [m behind the front axle], ``seat_y``, ``seat_height`` [m].
    """
    pts = ride_points(vehicle, seat)
    t = np.asarray(record.t, float)
    fs = 1.0 / float(np.mean(np.diff(t)))
    x = record["x"]
    out: dict = {}
    pose = np.asarray(record.body_pose, float)
    rot = _rotations(pose[:, 3:])  # once for the four points
    acc = {name: point_accelerations(t, pose, p, rot) for name, p in pts.items()}
    w_seat = stretch.window(x, pts.seat[0])
    ch = {axis: _channel(acc["seat"][:, i], fs, w_seat, kind)
          for i, (axis, kind) in enumerate((("x", "Wd"), ("y", "Wd"), ("z", "Wk")))}
    for axis, e in ch.items():
        out[f"seat_a_w{axis}"] = e.a_w
        out[f"seat_a_w{axis}_vdv"] = e.vdv
        out[f"seat_a_w{axis}_mtvv"] = e.mtvv
    out["seat_a_v"] = iso2631.vibration_total_value(ch["x"].a_w, ch["y"].a_w, ch["z"].a_w)
    out["seat_a_v_health"] = iso2631.vibration_total_value(ch["x"].a_w, ch["y"].a_w, ch["z"].a_w,
                                                           preset="health_seated")
    k = iso2631.AXIS_FACTORS["comfort_seat_surface"]
    out["seat_vdv_total"] = float(((k.kx * ch["x"].vdv) ** 4 + (k.ky * ch["y"].vdv) ** 4
                                   + (k.kz * ch["z"].vdv) ** 4) ** 0.25)
    out["seat_crest_factor_z"] = ch["z"].crest_factor
    out["seat_comfort"] = iso2631.comfort_reaction(out["seat_a_v"])
    out["seat_additional_methods"] = "; ".join(r for e in ch.values() for r in e.reasons)
    for name in ("front_left", "front_axle", "rear_axle"):
        e = _channel(acc[name][:, 2], fs, stretch.window(x, getattr(pts, name)[0]), "Wk")
        out[f"a_w_{name}"] = e.a_w
        out[f"vdv_{name}"] = e.vdv
    w_cg = stretch.window(x, 0.0)
    for angle in ("pitch", "roll"):
        v = record[angle][w_cg]
        out[f"{angle}_rms"] = float(np.sqrt(np.mean((v - v.mean()) ** 2)))
    static = static_wheel_loads(vehicle)
    fz = record["Fz"]
    for i, wheel in enumerate(WHEELS):
        w = stretch.window(x, pts.front_axle[0] if i < 2 else pts.rear_axle[0])
        out[f"dlc_{wheel}"] = dynamic_load_coefficient(fz[w, i], static[i])
        out[f"tfc_{wheel}"] = tyre_force_change(fz[w, i])
    s = pts.seat_position
    out.update(seat_x=s.x, seat_y=s.y, seat_height=s.height)
    return out


# ------------------------------------------------------------------------------------------------------
# Transfer functions


def _segment(fs: float, n: int) -> int:
    return int(min(n, max(64, round(FRF_SEGMENT * fs))))


def ride_frfs(record, vehicle: Vehicle, road, stretch: RideStretch) -> dict[str, FrequencyResponse]:
    """H1 transfer functions with coherence (:func:`lumped.evaluation.frf.estimate_frf`) of the full car
    in a ride ``record`` on ``road`` (``vehicle`` in the run's state) over ``stretch``:

    * ``front``: vertical acceleration of the body above the front-left wheel [m/s^2] per metre of the
      left track's height under the front axle (the quarter car's a_s / z_r);
    * ``rear``: vertical acceleration on the rear axle line per metre of the mean (symmetric) road height
      under the rear axle (the half car's a_s for z_rL = z_rR);
    * ``roll``: body roll [rad] per metre of the antisymmetric height (z_L - z_R)/2 under the rear axle
      (the half car's phi_s for z_rL = -z_rR).

    Road heights are the road's own at the wheels' x (no enveloping: the tyre's enveloping is part of the
    measured response)."""
    pts = ride_points(vehicle)
    t = np.asarray(record.t, float)
    fs = 1.0 / float(np.mean(np.diff(t)))
    x = record["x"]
    out = {}
    specs = (("front", pts.front_left, pts.front_axle[0]), ("rear", pts.rear_axle, pts.rear_axle[0]),
             ("roll", None, pts.rear_axle[0]))
    for name, point, ahead in specs:
        w = stretch.window(x, ahead)
        s = x[w] + ahead - stretch.x_road
        zl, zr = road.height(s, "left"), road.height(s, "right")
        if name == "front":
            u, y = zl, point_accelerations(t, record.body_pose, point)[w, 2]
        elif name == "rear":
            u, y = 0.5 * (zl + zr), point_accelerations(t, record.body_pose, point)[w, 2]
        else:
            u, y = 0.5 * (zl - zr), record["roll"][w]
        out[name] = estimate_frf(u, y, fs, _segment(fs, u.size))
    return out


def lumped_frfs(front, rear, road, speed: float, fs: float, t_cut: float) -> dict[str, FrequencyResponse]:
    """The lumped counterparts of :func:`ride_frfs` by the same estimator: ``front`` a quarter-car
    response (a_s against the left track), ``rear`` a half-car response (a_s against the mean track,
    phi_s against the antisymmetric part), both on ``road`` at ``speed`` [m/s] from t = 0 (road distance
    v t [m]) and sampled at ``fs`` [Hz]; the first ``t_cut`` [s] are left out."""
    out = {}
    for name, r, sig in (("front", front, "a_s"), ("rear", rear, "a_s"), ("roll", rear, "phi_s")):
        c = r.cut(t_cut)
        step = max(1, int(round(1.0 / (fs * float(c.t[1] - c.t[0])))))
        tt = c.t[::step]
        s = speed * tt
        zl, zr = road.height(s, "left"), road.height(s, "right")
        u = zl if name == "front" else 0.5 * (zl + zr) if name == "rear" else 0.5 * (zl - zr)
        rate = 1.0 / float(tt[1] - tt[0])
        out[name] = estimate_frf(u, c[sig][::step], rate, _segment(rate, u.size))
    return out


# ------------------------------------------------------------------------------------------------------
# The rear axle's roll: the half car's axle equation with what the full car adds


def rear_axle_roll_response(vehicle: Vehicle, suspension, frequencies, body_roll, speed: float,
                            roll_centre_lateral=None, roll_centre: bool = True) -> np.ndarray:
    """Rear-axle roll [rad] per metre of antisymmetric road height (z_L - z_R)/2 at ``frequencies`` [Hz]:
    the half car's axle roll equation (eq. 8, linearised) driven by the body roll ``body_roll`` (complex,
    [rad/m], e.g. the full car's), with what the full car's rear axle adds to it. A hand calculation of
    why the full car's axle rolls differently from the half car's.

    The axle rolls about its roll centre, h = ``roll_centre_height_rear`` [m] above the road, so its roll
    phi_u swings the contact patches sideways by h phi_u relative to the body's roll-centre point, which
    itself moves sideways by y_rc (``roll_centre_lateral``, complex [m/m]; None: held, y_rc = 0). The
    rolling tyres resist that with their lateral force, a first-order relaxation of the Magic Formula's
    cornering stiffness C (at the static rear wheel load): F_y = -C s y / (v + sigma s) per tyre, sigma the
    relaxation length [m], v = ``speed`` [m/s]. Its moment -2 F_y h about the roll axis adds the roll
    stiffness 2 K(s) h^2 (K(s) = C s / (v + sigma s)) against the road, and two small terms of the same
    geometry: the tyre load F_z0 normal to the cross-sloped road pushes sideways (-F_z0 phi_r per tyre),
    and the spring seats e = wheel-centre height - h from the roll axis carry the static spring load F_0
    (roll stiffness -2 F_0 e). With ``roll_centre`` False only the half car's equation is left (h = 0
    leaves the seat term)::

        (I_u s^2 + K_t + K_s + 2 K h^2) phi_u = K_t phi_r + K_s phi_s - 2 K h y_rc - 2 F_z0 h phi_r
        K_t = 2 y_t^2 (k_t + c_t s), K_s = 2 y_s^2 k + 2 y_d^2 c s + 4 y_s^2 k_arb - 2 F_0 e

    ``vehicle``: the vehicle in its load state; ``suspension``: the suspension set (its rear leg, linear
    about the static travel); ``frequencies``: [Hz]; ``body_roll``: body roll per metre of (z_L - z_R)/2 at
    each frequency [rad/m]; ``speed``: [m/s]; ``roll_centre_lateral``: sideways motion of the body's rear
    roll-centre point per metre of (z_L - z_R)/2 [m/m]; ``roll_centre``: include the terms of the roll
    centre's geometry.
    """
    p = dataclasses.replace(half_car.HalfCarParams.from_vehicle(vehicle), leg=suspension.rear_leg(vehicle))
    k = p.leg.spring.slope(p.leg.design_deflection + p.static_travel)
    c = p.leg.damper.slope(0.0)
    s = 2j * np.pi * np.asarray(frequencies, float)
    ys, yd, yt = p.spring_half_track, p.damper_half_track, p.tyre_half_track
    kt = 2.0 * yt * yt * (p.tyre_stiffness + p.tyre_damping * s)
    ks = 2.0 * k * ys * ys + 2.0 * c * yd * yd * s + p.arb_rate * (2.0 * ys) ** 2
    phi_r = 1.0 / yt  # road roll per metre of (z_L - z_R)/2
    num = kt * phi_r + ks * np.asarray(body_roll, complex)
    den = p.axle_roll_inertia * s * s + kt + ks
    if roll_centre:
        rear = VanGeometry.from_vehicle(vehicle).rear
        h = rear.roll_axis_z
        tyre = MagicFormulaTyre.from_vehicle_tyre(vehicle.tyre)
        fz = static_wheel_loads(vehicle)[2]
        lateral = tyre.cornering_stiffness(fz) * s / (speed + tyre.relaxation_lengths(fz)[1] * s)
        geometric = -2.0 * vehicle.rear_spring_static_load * rear.mount_dz
        y_rc = 0.0 if roll_centre_lateral is None else np.asarray(roll_centre_lateral, complex)
        num = num + geometric * np.asarray(body_roll, complex) - 2.0 * lateral * h * y_rc - 2.0 * fz * h * phi_r
        den = den + geometric + 2.0 * lateral * h * h
    return num / den
