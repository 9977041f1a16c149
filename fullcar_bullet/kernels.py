"""The per-wheel tyre computation of the step loop, compiled with numba.

:func:`wheel_force` does, for one wheel and one step, everything between the pybullet states and the force
to apply: the wheel's frame on the ground, the contact-point velocity, the radial spring-damper load,
the relaxation-length slip states, the combined-slip Magic Formula (the equations of
:mod:`fullcar_bullet.tyre`) and the spin-joint torque (drive and rolling resistance; the brakes are
friction motors, see :mod:`fullcar_bullet.sim`). It is plain scalar
maths over floats -- the same code runs interpreted as ``wheel_force.py_func``, which is the reference
``tests/test_fullcar_tyre.py`` compares with, together with the independent Python closure
:meth:`fullcar_bullet.tyre.MagicFormulaTyre.force_function`. It is compiled because in CPython it cost
about 10 us of the ~40 us step budget (measured); one compiled call per wheel costs about 0.4 us.

The parameters come packed in one float array (:func:`pack_tyre`), indices named by the upper-case
constants (``PKY1`` ...) of this module.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from numba import njit, types

from fullcar_bullet.tyre import RELAXATION_LOAD_FLOOR
from lumped.models.kernels import leg_force_pair
from lumped.vehicle.description import Vehicle

# The packed parameters: the wheel's radial law and step, the road friction and the Magic Formula 5.2
# coefficients of the vehicle's .tir file (lower-case .tir names; lmux, lmuy include the road friction).
_NAMES = ("r0", "kt", "ct", "dt", "fz0", "fz_floor", "v_low", "c_low", "rr_moment", "fade",
          "ptx1", "ptx2", "ptx3", "pty1", "pty2", "lsgkp", "lsgal",
          "cx", "pdx1", "pdx2", "pex1", "pex2", "pex3", "pex4", "pkx1", "pkx2", "pkx3", "phx1", "phx2",
          "pvx1", "pvx2", "lmux", "lex", "lkx", "lhx", "lvx",
          "cy", "pdy1", "pdy2", "pey1", "pey2", "pey3", "pky1", "pky2", "phy1", "phy2", "pvy1", "pvy2",
          "lmuy", "ley", "lky", "lhy", "lvy",
          "rbx1", "rbx2", "rcx1", "rex1", "rex2", "rhx1", "lxal",
          "rby1", "rby2", "rby3", "rcy1", "rey1", "rey2", "rhy1", "rhy2", "rvy1", "rvy2", "rvy4", "rvy5", "rvy6",
          "lyka", "lvyka",
          "qbz1", "qbz2", "qbz3", "qbz9", "qbz10", "qcz1", "qdz1", "qdz2", "qdz6", "qdz7", "qez1", "qez2", "qez3",
          "qez4", "qhz1", "qhz2", "ssz1", "ssz2", "ltr", "lres", "ls", "fnomin")
(R0, KT, CT, DT, FZ0, FZ_FLOOR, V_LOW, C_LOW, RR_MOMENT, FADE,
 PTX1, PTX2, PTX3, PTY1, PTY2, LSGKP, LSGAL,
 CX, PDX1, PDX2, PEX1, PEX2, PEX3, PEX4, PKX1, PKX2, PKX3, PHX1, PHX2, PVX1, PVX2, LMUX, LEX, LKX, LHX, LVX,
 CY, PDY1, PDY2, PEY1, PEY2, PEY3, PKY1, PKY2, PHY1, PHY2, PVY1, PVY2, LMUY, LEY, LKY, LHY, LVY,
 RBX1, RBX2, RCX1, REX1, REX2, RHX1, LXAL,
 RBY1, RBY2, RBY3, RCY1, REY1, REY2, RHY1, RHY2, RVY1, RVY2, RVY4, RVY5, RVY6, LYKA, LVYKA,
 QBZ1, QBZ2, QBZ3, QBZ9, QBZ10, QCZ1, QDZ1, QDZ2, QDZ6, QDZ7, QEZ1, QEZ2, QEZ3, QEZ4, QHZ1, QHZ2, SSZ1, SSZ2,
 LTR, LRES, LS, FNOMIN) = range(len(_NAMES))
P = {name: i for i, name in enumerate(_NAMES)}


# Wheel speed [rad/s] below which the rolling-resistance torque fades linearly to zero (a regularised sign
# function, ~0.3 m/s; with the small rolling-resistance torque the regularised loop is slow and stable).
RR_FADE_SPIN = 1.0


def pack_tyre(vehicle: Vehicle, dt: float, friction: float) -> np.ndarray:
    """The wheel kernel's parameters: tyre radius, radial rate and damping, step dt [s], road friction scale
    (multiplies LMUX and LMUY) and the Magic Formula data of the vehicle's tyre (rolling resistance moment
    QSY1 Fz R0 LMY).

    ``vehicle``: the vehicle (its tyre); ``dt``: physics step [s]; ``friction``: road friction scale [-] on LMUX
    and LMUY.
    """
    t = vehicle.tyre
    c = t.magic_formula
    vals = {name: getattr(c, name) for name in _NAMES if hasattr(c, name)}
    vals.update(r0=t.unloaded_radius, kt=t.vertical_stiffness, ct=t.vertical_damping, dt=dt,
                fz0=t.nominal_load, fz_floor=RELAXATION_LOAD_FLOOR * t.nominal_load, v_low=t.low_speed_threshold,
                c_low=t.low_speed_damping, rr_moment=c.qsy1 * c.lmy * t.unloaded_radius, fade=1.0 / RR_FADE_SPIN,
                cx=c.pcx1 * c.lcx, cy=c.pcy1 * c.lcy, lmux=c.lmux * friction, lmuy=c.lmuy * friction)
    return np.array([float(vals[n]) for n in _NAMES])


@njit(cache=True)
def _mf(b, e, x, c):
    """C atan(B x - E (B x - atan(B x))), the argument of the Magic Formula's sine or cosine."""
    bx = b * x
    return c * math.atan(bx - e * (bx - math.atan(bx)))


@njit(cache=True)
def _sgn(x):
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


@njit(cache=True)
def magic_formula(p, fz, kappa, ta, side):
    """Combined-slip Magic Formula 5.2 (Fx, Fy, Mz) [N, N, N m] with the parameters ``p`` of
    :func:`pack_tyre`, at load ``fz`` [N] > 0, slip ratio ``kappa`` [-], ``ta`` = tan(alpha) [-] and ``side``
    +1 (the file's tyre side) or -1 (mirrored); the equations of :mod:`fullcar_bullet.tyre`."""
    if side < 0.0:
        ta = -ta
    fz0 = p[FZ0]
    dfz = (fz - fz0) / fz0
    # longitudinal, pure slip
    cx = p[CX]
    kx = kappa + (p[PHX1] + p[PHX2] * dfz) * p[LHX]
    dx = (p[PDX1] + p[PDX2] * dfz) * p[LMUX] * fz
    ex = (p[PEX1] + p[PEX2] * dfz + p[PEX3] * dfz * dfz) * (1.0 - p[PEX4] * _sgn(kx)) * p[LEX]
    if ex > 1.0:
        ex = 1.0
    kxk = fz * (p[PKX1] + p[PKX2] * dfz) * math.exp(p[PKX3] * dfz) * p[LKX]
    fx0 = dx * math.sin(_mf(kxk / (cx * dx), ex, kx, cx)) + fz * (p[PVX1] + p[PVX2] * dfz) * p[LVX] * p[LMUX]
    # lateral, pure slip
    cy = p[CY]
    shy = (p[PHY1] + p[PHY2] * dfz) * p[LHY]
    ay = ta + shy
    muy = (p[PDY1] + p[PDY2] * dfz) * p[LMUY]
    ey = (p[PEY1] + p[PEY2] * dfz) * (1.0 - p[PEY3] * _sgn(ay)) * p[LEY]
    if ey > 1.0:
        ey = 1.0
    # sin(2 atan(x)) = 2 x / (1 + x^2) and cos(atan(x)) = 1 / sqrt(1 + x^2): the same values with fewer
    # transcendental calls (the tyre is most of the compiled step's arithmetic)
    xk = fz / (p[PKY2] * fz0)
    kya = p[PKY1] * fz0 * (2.0 * xk / (1.0 + xk * xk)) * p[LKY]
    by = kya / (cy * muy * fz)
    svy = fz * (p[PVY1] + p[PVY2] * dfz) * p[LVY] * p[LMUY]
    fy0 = muy * fz * math.sin(_mf(by, ey, ay, cy)) + svy
    # combined slip
    e = p[REX1] + p[REX2] * dfz
    if e > 1.0:
        e = 1.0
    xk = p[RBX2] * kappa
    b = p[RBX1] / math.sqrt(1.0 + xk * xk) * p[LXAL]
    fx = fx0 * math.cos(_mf(b, e, ta + p[RHX1], p[RCX1])) / math.cos(_mf(b, e, p[RHX1], p[RCX1]))
    shyk = p[RHY1] + p[RHY2] * dfz
    e = p[REY1] + p[REY2] * dfz
    if e > 1.0:
        e = 1.0
    xk = p[RBY2] * (ta - p[RBY3])
    b = p[RBY1] / math.sqrt(1.0 + xk * xk) * p[LYKA]
    fyp = fy0 * math.cos(_mf(b, e, kappa + shyk, p[RCY1])) / math.cos(_mf(b, e, shyk, p[RCY1]))
    fy = fyp
    if p[RVY6] != 0.0:  # the kappa-induced side force S_Vyk (zero, and skipped, when RVY6 is)
        xk = p[RVY4] * ta
        fy += (muy * fz * (p[RVY1] + p[RVY2] * dfz) / math.sqrt(1.0 + xk * xk)
               * math.sin(p[RVY5] * math.atan(p[RVY6] * kappa)) * p[LVYKA])
    # aligning torque: pneumatic trail, residual torque, arm of Fx
    r0 = p[R0]
    cos_a = 1.0 / math.sqrt(1.0 + ta * ta)
    at = ta + p[QHZ1] + p[QHZ2] * dfz
    ar = ta + shy + svy / kya
    lmuy = p[LMUY]
    bt = (p[QBZ1] + p[QBZ2] * dfz + p[QBZ3] * dfz * dfz) * p[LKY] / lmuy
    ct = p[QCZ1]
    et = (p[QEZ1] + p[QEZ2] * dfz + p[QEZ3] * dfz * dfz) * (1.0 + p[QEZ4] * (2.0 / math.pi) * math.atan(bt * ct * at))
    if et > 1.0:
        et = 1.0
    kk = (kxk / kya * kappa) ** 2
    at_eq = math.atan(math.sqrt(math.tan(at) ** 2 + kk)) * _sgn(at)
    ar_eq = math.atan(math.sqrt(math.tan(ar) ** 2 + kk)) * _sgn(ar)
    t = fz * (p[QDZ1] + p[QDZ2] * dfz) * p[LTR] * r0 / p[FNOMIN] * math.cos(_mf(bt, et, at_eq, ct)) * cos_a
    br = p[QBZ9] * p[LKY] / lmuy + p[QBZ10] * by * cy
    xk = br * ar_eq
    mzr = fz * r0 * (p[QDZ6] + p[QDZ7] * dfz) * p[LRES] * lmuy * cos_a / math.sqrt(1.0 + xk * xk)
    mz = -t * fyp + mzr + r0 * (p[SSZ1] + p[SSZ2] * fy / p[FNOMIN]) * p[LS] * fx
    if side < 0.0:
        return fx, -fy, -mz
    return fx, fy, mz


@njit(cache=True)
def wheel_force(p, contact, px, py, pz, qx, qy, qz, qw, vx, vy, vz, wx, wy, wz, omega, hz, nx, ny, nz,
                ground_vz, ux, uy, drive_torque, side):
    """One wheel, one step.

    Inputs: ``p`` the parameters of :func:`pack_tyre`; ``contact`` 1.0 if the ray(s) hit the road else 0.0;
    wheel centre (px, py, pz) [m], wheel
    orientation quaternion (qx, qy, qz, qw), wheel-centre velocity (vx, vy, vz) [m/s] and angular velocity
    (wx, wy, wz) [rad/s] in the world frame; spin speed ``omega`` [rad/s] relative to the hub; road height
    ``hz`` [m] under the wheel and road normal (nx, ny, nz); vertical road velocity ``ground_vz`` [m/s];
    carcass deflections ``ux``, ``uy`` [m]; ``drive_torque`` [N m]; ``side`` +1 for a wheel on the side the
    tyre data was measured on, -1 for its mirror image (:func:`fullcar_bullet.tyre.side_of`).

    Returns (Gx, Gy, Gz) [N] the world-frame force to apply at (px, py, hz), Fz, Fx, Fy [N] in the wheel
    frame, the new ux, uy [m], the spin-joint torque [N m] (drive minus rolling resistance), the
    clearance of the lowest tyre point above the road [m] (negative: deflection) and the aligning torque
    Mz [N m] about the road normal (n_x, n_y, n_z), positive anticlockwise seen from above.

    ``p``: the packed tyre parameters of :func:`pack_tyre` (they carry the step dt); ``drive_torque``: drive
    torque on the wheel [N m].
    """
    r0, kt, ct, dt = p[R0], p[KT], p[CT], p[DT]
    # spin axis (wheel y axis) from the quaternion
    ax = 2.0 * (qx * qy - qw * qz)
    ay = 1.0 - 2.0 * (qx * qx + qz * qz)
    az = 2.0 * (qy * qz + qw * qx)
    if contact > 0.0:
        d = pz - hz
        defl = r0 - d
    else:
        d = r0 + 1.0
        defl = -1.0
        nx, ny, nz = 0.0, 0.0, 1.0
    # wheel frame on the ground: forward = axis x normal, lateral = normal x forward
    fx_ = ay * nz - az * ny
    fy_ = az * nx - ax * nz
    fz_ = ax * ny - ay * nx
    s = 1.0 / math.sqrt(fx_ * fx_ + fy_ * fy_ + fz_ * fz_)
    fx_, fy_, fz_ = fx_ * s, fy_ * s, fz_ * s
    lx_ = ny * fz_ - nz * fy_
    ly_ = nz * fx_ - nx * fz_
    lz_ = nx * fy_ - ny * fx_
    # contact-point velocity of the non-spinning carrier: v + (w - (w.a) a) x (0, 0, -d)
    wa = wx * ax + wy * ay + wz * az
    vcx = vx - (wy - wa * ay) * d
    vcy = vy + (wx - wa * ax) * d
    v_long = vcx * fx_ + vcy * fy_ + vz * fz_
    v_lat = vcx * lx_ + vcy * ly_ + vz * lz_
    fz = 0.0
    if defl > 0.0:
        fz = kt * defl - ct * (vx * nx + vy * ny + (vz - ground_vz) * nz)
        if fz < 0.0:
            fz = 0.0
    v_sx = omega * (r0 - fz / (3.0 * kt)) - v_long
    # relaxation lengths (MF 5.2) at the load, floored so they stay finite when the wheel unloads
    fz0 = p[FZ0]
    f = fz if fz > p[FZ_FLOOR] else p[FZ_FLOOR]
    dfz = (f - fz0) / fz0
    sig_k = f * (p[PTX1] + p[PTX2] * dfz) * math.exp(-p[PTX3] * dfz) * r0 / p[FNOMIN] * p[LSGKP]
    xa = f / (p[PTY2] * fz0)
    sig_a = p[PTY1] * (2.0 * xa / (1.0 + xa * xa)) * r0 * fz0 / p[FNOMIN] * p[LSGAL]  # sin(2 atan(x))
    avx = abs(v_long)
    ux = (ux + dt * v_sx) / (1.0 + dt * avx / sig_k)
    uy = (uy + dt * v_lat) / (1.0 + dt * avx / sig_a)
    fx = 0.0
    fy = 0.0
    mz = 0.0
    if fz > 0.0:
        fx, fy, mz = magic_formula(p, fz, ux / sig_k, uy / sig_a, side)
        v_low = p[V_LOW]
        if avx < v_low:
            w = 1.0 - avx / v_low
            fx += w * p[C_LOW] * v_sx
            fy -= w * p[C_LOW] * v_lat
            mz *= 1.0 - w
    sg = omega * p[FADE]
    if sg > 1.0:
        sg = 1.0
    elif sg < -1.0:
        sg = -1.0
    return (fx * fx_ + fy * lx_ + fz * nx, fx * fy_ + fy * ly_ + fz * ny, fx * fz_ + fy * lz_ + fz * nz,
            fz, fx, fy, ux, uy, drive_torque - p[RR_MOMENT] * fz * sg, -defl if contact > 0.0 else r0, mz)


# --------------------------------------------------------------------------------------------------------
# The whole step of the van: suspension (struts, rear axle, anti-roll bars) and the four tyres in one call.
# Its constants come packed in one float array (pack_van), indices named below.
(VAN_CT, VAN_K_ARB_F, VAN_YS, VAN_YD, VAN_E, VAN_K_ARB_R, VAN_RAY_LENGTH) = range(7)
# Layout of the ``out`` array van_step fills: Fz, Fx, Fy, Mz, clearance (4 each, FL FR RL RR), travel FL FR
# RL RR, the sums of the tyres' world-frame Gx, Gy; then its working space: the spin-joint torques (4), per
# wheel the world force, its point and the aligning torque vector (3 each), the tyre loads' joint forces
# (11, joint_loads), the base force and torque (6), the road under the wheels (4 x 5, road_from_hits) and the
# steering servos' actuator torques FL, FR, rear axle (3).
OUT_FZ, OUT_FX, OUT_FY, OUT_MZ, OUT_CLEAR, OUT_TRAVEL = 0, 4, 8, 12, 16, 20
OUT_SUM_FX, OUT_SUM_FY, OUT_TQ, OUT_G, OUT_POINT, OUT_MZV, OUT_Q, OUT_BASE, OUT_ROAD, OUT_SERVO, OUT_SIZE = (
    24, 25, 26, 30, 42, 54, 66, 77, 83, 103, 106)


def pack_van(travel_per_q: float, k_arb_front: float, spring_half_track: float, damper_half_track: float,
             mount_dz: float, k_arb_rear: float, ray_length: float) -> np.ndarray:
    """The step constants of :func:`van_step` as one float array: the front strut's ``travel_per_q``
    (cos of its tilt) [-], the front anti-roll bar's rate ``k_arb_front`` [N/m], the rear spring seats'
    ``spring_half_track`` [m], the rear damper mounts' ``damper_half_track`` [m], their height ``mount_dz``
    [m] below the roll axis (:class:`fullcar_bullet.model.RearGeometry`), the rear bar's rate
    ``k_arb_rear`` [N/m] and the rays' length ``ray_length`` [m] below the wheel centre."""
    return np.array([travel_per_q, k_arb_front, spring_half_track, damper_half_track, mount_dz, k_arb_rear,
                     ray_length], dtype=np.float64)


@njit(cache=True)
def van_step(tp, cfg, leg_f, leg_r, q_fl, v_fl, q_fr, v_fr, q_h, v_h, psi, v_psi, w_fl, w_fr, w_rl, w_rr, st,
             p0, o0, v0, r0, p1, o1, v1, r1, p2, o2, v2, r2, p3, o3, v3, r3, hits, drive, ground_vz, sides, ctl,
             aero_f, aero_p, slip, out):
    """:func:`van_core` on the road that pybullet's ``rayTestBatch`` found: ``hits`` holds n rays per wheel,
    wheel after wheel (the ray path, for worlds whose ground is not a plane or heightfield of
    :func:`pack_ground`, e.g. the four-post rig). Returns :func:`van_core`'s joint forces, base wrench and
    wheel outputs.

    The states, constants and outputs ``tp``, ``cfg``, ``leg_f``, ``leg_r``, ``q_fl``, ``v_fl``, ``q_fr``,
    ``v_fr``, ``q_h``, ``v_h``, ``psi``, ``v_psi``, ``w_fl``, ``w_fr``, ``w_rl``, ``w_rr``, ``st``, ``p0``,
    ``o0``, ``v0``, ``r0``, ``p1``, ``o1``, ``v1``, ``r1``, ``p2``, ``o2``, ``v2``, ``r2``, ``p3``, ``o3``,
    ``v3``, ``r3``, ``drive``, ``ground_vz``, ``sides``, ``ctl``, ``aero_f``, ``aero_p``, ``slip``, ``out``: as
    in :func:`van_core` (with their units there).
    """
    road = out[OUT_ROAD:OUT_ROAD + 20]
    road_from_hits(hits, road)
    return van_core(tp, cfg, leg_f, leg_r, q_fl, v_fl, q_fr, v_fr, q_h, v_h, psi, v_psi, w_fl, w_fr, w_rl, w_rr,
                    st, p0, o0, v0, r0, p1, o1, v1, r1, p2, o2, v2, r2, p3, o3, v3, r3, road, drive, ground_vz, sides,
                    ctl, aero_f, aero_p, slip, out)


@njit(cache=True)
def van_core(tp, cfg, leg_f, leg_r, q_fl, v_fl, q_fr, v_fr, q_h, v_h, psi, v_psi, w_fl, w_fr, w_rl, w_rr, st,
             p0, o0, v0, r0, p1, o1, v1, r1, p2, o2, v2, r2, p3, o3, v3, r3, road, drive, ground_vz, sides, ctl,
             aero_f, aero_p, slip, out):
    """Every force of one step of the van from pybullet's query results and the road under the wheels.

    ``tp``: the tyre parameters (:func:`pack_tyre`); ``cfg``: the step constants (:func:`pack_van`);
    ``leg_f``, ``leg_r``: the front and rear suspension legs packed (:func:`lumped.models.kernels.pack_leg`:
    the same characteristic objects as the lumped models, the exp dampers tabulated to 1e-6 of the force);
    ``q_fl``, ``v_fl``, ``q_fr``, ``v_fr``: the front strut joints' positions [m] and rates [m/s]; ``q_h``,
    ``v_h``: the rear heave joint's [m, m/s]; ``psi``, ``v_psi``: the rear roll joint's [rad, rad/s];
    ``w_fl``, ``w_fr``, ``w_rl``, ``w_rr``: the spin joints' rates [rad/s]; ``st``: the steering joints'
    angles and rates FL, FR, rear axle (6, [rad, rad/s]) and the spin joints' angles FL, FR, RL, RR (4,
    [rad]); from ``getLinkStates`` (with velocities and forward kinematics), world frame, wheels FL, FR,
    RL, RR: the wheel centres ``p0``, ``p1``, ``p2``, ``p3`` [m], their orientation quaternions ``o0``,
    ``o1``, ``o2``, ``o3`` [-], the centres' velocities ``v0``, ``v1``, ``v2``, ``v3`` [m/s] and the wheels'
    angular velocities ``r0``, ``r1``, ``r2``, ``r3`` [rad/s]; ``road``: the road under each wheel, five
    values (contact 1/0, height [m], unit normal x, y, z) per wheel (:func:`road_from_hits`,
    :func:`road_from_ground`); ``drive``: the four spin joints' drive torques [N m]; ``ground_vz``: the
    vertical velocities of the surfaces under the wheels [m/s]; ``sides``: the tyre side of each wheel
    (:func:`fullcar_bullet.tyre.side_of`); ``ctl``: the steering servos' block ramp, gains and step count
    (:func:`joint_loads`, updated in place); ``aero_f``, ``aero_p``: the aerodynamic drag [N] and its point
    [m]; ``slip``: the carcass deflections ux (4), uy (4) [m], updated in
    place; ``out``: filled with the outputs named by ``OUT_*`` [N, N m, m].

    The suspension follows :func:`fullcar_bullet.sim.front_strut_forces` and
    :func:`fullcar_bullet.sim.rear_axle_forces` term by term, each tyre is :func:`wheel_force` on its row of
    ``road``; the tyre loads' projection on the joints and the steering servos are :func:`joint_loads`.
    Returns the eleven joint forces (struts [N], heave [N], roll [N m], spin joints, front steering joints,
    rear axle steer joint [N m]; the tyre loads included unless in the reference mode), the base force [N]
    and torque [N m] about the drag's point, and per wheel the world-frame tyre force [N], its point of
    application [m], the aligning torque vector [N m] and Fz [N].
    """
    ct = cfg[VAN_CT]
    # front struts: wheel-referred travel q cos(tilt), the leg and the bar act as -F cos(tilt) on the joint
    tfl = q_fl * ct
    tfr = q_fr * ct
    farb = cfg[VAN_K_ARB_F] * (tfl - tfr)
    el, dl = leg_force_pair(leg_f, tfl, v_fl * ct)
    er, dr = leg_force_pair(leg_f, tfr, v_fr * ct)
    q_fl = -((el + dl) + farb) * ct
    q_fr = -((er + dr) - farb) * ct
    # rear axle: seats at +-ys, damper mounts at +-yd, both e below the roll axis
    qh, vh, vpsi = q_h, v_h, v_psi
    ys, yd, e = cfg[VAN_YS], cfg[VAN_YD], cfg[VAN_E]
    sp, cp = math.sin(psi), math.cos(psi)
    drop = e * (cp - 1.0)
    tl, tr = qh + ys * sp + drop, qh - ys * sp + drop
    jl, jr = ys * cp - e * sp, -ys * cp - e * sp
    ml, mr = yd * cp - e * sp, -yd * cp - e * sp
    farb = cfg[VAN_K_ARB_R] * (tl - tr)
    el, fdl = leg_force_pair(leg_r, tl, vh + ml * vpsi)
    er, fdr = leg_force_pair(leg_r, tr, vh + mr * vpsi)
    el += farb
    er -= farb
    q_heave = -(el + er + fdl + fdr)
    q_roll = -(el * jl + er * jr + fdl * ml + fdr * mr)
    out[OUT_TRAVEL] = tfl
    out[OUT_TRAVEL + 1] = tfr
    out[OUT_TRAVEL + 2] = tl
    out[OUT_TRAVEL + 3] = tr
    # tyres
    length = cfg[VAN_RAY_LENGTH]
    # the four tyres through one call site (four inlined copies of the tyre made the compile 4x longer)
    wheels = ((p0, o0, v0, r0), (p1, o1, v1, r1), (p2, o2, v2, r2), (p3, o3, v3, r3))
    omegas = (w_fl, w_fr, w_rl, w_rr)
    sum_fx = 0.0
    sum_fy = 0.0
    for i in range(4):
        pos, orn, vel, rot = wheels[i]
        _van_tyre(tp, i, pos, orn, vel, rot, road, omegas[i], drive[i], ground_vz[i], sides[i], length, slip, out)
        if out[OUT_FZ + i] > 0.0:
            sum_fx += out[OUT_G + 3 * i]
            sum_fy += out[OUT_G + 3 * i + 1]
    out[OUT_SUM_FX] = sum_fx
    out[OUT_SUM_FY] = sum_fy
    joint_loads(ctl, st, psi, p0, o0, p1, o1, p2, o2, p3, o3, e, aero_f, aero_p, out)
    jq, b = OUT_Q, OUT_BASE
    return ((q_fl + out[jq], q_fr + out[jq + 1], q_heave + out[jq + 2], q_roll + out[jq + 3],
             out[OUT_TQ] + out[jq + 4], out[OUT_TQ + 1] + out[jq + 5], out[OUT_TQ + 2] + out[jq + 6],
             out[OUT_TQ + 3] + out[jq + 7], out[jq + 8], out[jq + 9], out[jq + 10]),
            (out[b], out[b + 1], out[b + 2]), (out[b + 3], out[b + 4], out[b + 5]),
            (_wheel_out(out, np.int64(0)), _wheel_out(out, np.int64(1)), _wheel_out(out, np.int64(2)),
             _wheel_out(out, np.int64(3))))


# The steering servos and the tyre loads' projection (joint_loads): the block's ramp (start angles, rates FL,
# FR, rear axle), the step count within the block, the step [s], the servo gains and torque limits per
# joint, the aligning torque switch, the rear wheels' half track, sin(tilt) of the front struts and the mode
# (0: the tyre loads as joint forces and a base wrench; 1: the reference step, which applies them at the
# contact points itself and steers with Bullet's velocity motors, so the servos are off).
(C_REF, C_RATE, C_K, C_DT, C_KP, C_KD, C_LIM, C_MZ, C_HT, C_SIN_TILT, C_MODE, C_SIZE) = (
    0, 3, 6, 7, 8, 11, 14, 17, 18, 19, 20, 21)
# Servo gains as fractions of the deadbeat gains I/dt (rate) and I/dt^2 (angle), I the inertia steered:
# closed-loop poles of modulus sqrt(1 - SERVO_GAIN) = 0.71 per step, stable for any true inertia above
# SERVO_GAIN * 3/4 = 0.375 of I.
SERVO_GAIN = 0.5


def pack_steer(dt: float, inertias, limits, aligning_torque: bool, rear_half_track: float, strut_tilt: float,
               reference: bool = False) -> np.ndarray:
    """The array of :func:`joint_loads` (ramp and step count zero): step ``dt`` [s], ``inertias`` [kg m^2]
    about the three steering axes (FL, FR, rear axle; the steered subtrees' moments of inertia), the servos'
    torque ``limits`` [N m], whether the tyres' ``aligning_torque`` is applied, the rear wheels'
    ``rear_half_track`` [m], the front struts' ``strut_tilt`` [rad] and ``reference`` (the reference step:
    servos off, the tyre loads applied by the caller)."""
    c = np.zeros(C_SIZE)
    c[C_DT] = dt
    for j in range(3):
        c[C_KP + j] = SERVO_GAIN * inertias[j] / (dt * dt)
        c[C_KD + j] = SERVO_GAIN * inertias[j] / dt
        c[C_LIM + j] = 0.0 if reference else limits[j]
    c[C_MZ] = 1.0 if aligning_torque else 0.0
    c[C_HT] = rear_half_track
    c[C_SIN_TILT] = math.sin(strut_tilt)
    c[C_MODE] = 1.0 if reference else 0.0
    return c


@njit(cache=True, forceinline=True)
def _columns(q):
    """The rotation matrix columns x, y, z of quaternion ``q`` (x, y, z, w)."""
    x, y, z, w = q
    return ((1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z), 2.0 * (x * z - w * y)),
            (2.0 * (x * y - w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z + w * x)),
            (2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)))


@njit(cache=True, forceinline=True)
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True, forceinline=True)
def _moment(out, i, ox, oy, oz, mz_on):
    """Moment [N m] about the point (ox, oy, oz) [m] of tyre ``i``'s force at its contact point, plus its
    aligning torque when ``mz_on``; zero for a wheel off the road (nothing is applied then)."""
    if out[OUT_FZ + i] <= 0.0:
        return 0.0, 0.0, 0.0
    g, pt, m = OUT_G + 3 * i, OUT_POINT + 3 * i, OUT_MZV + 3 * i
    rx, ry, rz = out[pt] - ox, out[pt + 1] - oy, out[pt + 2] - oz
    gx, gy, gz = out[g], out[g + 1], out[g + 2]
    return (ry * gz - rz * gy + mz_on * out[m], rz * gx - rx * gz + mz_on * out[m + 1],
            rx * gy - ry * gx + mz_on * out[m + 2])


@njit(cache=True)
def joint_loads(ctl, st, psi, p0, o0, p1, o1, p2, o2, p3, o3, e, aero_f, aero_p, out):
    """The tyre loads as generalised forces, and the steering servos.

    A force G at a point P of a link of Bullet's multibody (and a torque M on it) acts on the motion as
    J^T (G, M): a force along each prismatic joint axis a of the chain from the base, a . G, a torque about
    each revolute axis k through o, k . ((P - o) x G + M), and the whole wrench on the base. So the four
    tyres (force at the contact point, aligning torque about the road normal, as :func:`van_core` left them
    in ``out``) and the aerodynamic drag go to the joints along each wheel's chain (front: strut, steering,
    spin; rear: heave, axle steer, axle roll, spin) and to the base as one force at the drag's point and one
    torque: two pybullet calls and the joint array, where applying them at the contact points took nine.
    The joint axes come from the wheels' orientations and the joint angles (every frame of the van is
    parallel to the chassis at zero joint angles, :mod:`fullcar_bullet.model`).

    The steering joints are servos that follow the block's ramp (angle ctl[C_REF + j] + rate
    ctl[C_RATE + j] x time into the block): discrete PD torques at SERVO_GAIN of the deadbeat gains, with
    the tyre loads' moment about the steering axis subtracted, the actuator torque clipped to the joint's
    torque limit; so the steering follows its ramp as a velocity motor would (the tyre moments reach the
    body through the steering) without a constraint in Bullet's solver. Advances the step count ctl[C_K].

    Writes the servos' actuator torques [N m] to out[OUT_SERVO:], the eleven joint forces' tyre parts (struts
    [N], heave [N], roll [N m], spins FL, FR, RL, RR, steering FL, FR, rear axle [N m]; the servo torques
    included) to out[OUT_Q:], the base force [N] and torque [N m] (about ``aero_p``) to out[OUT_BASE:]. In the
    reference mode (ctl[C_MODE] = 1) only the servo torques (zero: their limits are) are written, as the caller
    applies the tyre loads itself.

    ``ctl``: the array of :func:`pack_steer` (ramp set per block); ``st``: steering angles and rates (6,
    [rad, rad/s]) and spin angles (4, [rad]) as in :func:`van_core`; ``psi``: the rear axle's roll relative
    to its yaw link [rad]; ``p0``, ``o0``, ``p1``, ``o1``, ``p2``, ``o2``, ``p3``, ``o3``: the wheel centres [m]
    and orientations (quaternions) FL, FR, RL, RR;
    ``e``: the rear wheel centres' offset along the axle's z axis from its roll axis [m]
    (:class:`fullcar_bullet.model.RearGeometry` ``mount_dz``); ``aero_f``: the drag force [N], ``aero_p``:
    its point [m]; ``out``: the step's outputs.
    """
    mz_on = ctl[C_MZ]
    ref = ctl[C_MODE] > 0.0
    q = out[OUT_Q:OUT_Q + 11]
    q[:] = 0.0
    # front corners: wheel W = hub H R_y(phi), hub = upright U R_z(delta), U parallel to the chassis
    for i in range(2):
        pos, orn = (p0, o0) if i == 0 else (p1, o1)
        wx, wy, wz = _columns(orn)
        cphi, sphi = math.cos(st[6 + i]), math.sin(st[6 + i])
        hx = (cphi * wx[0] + sphi * wz[0], cphi * wx[1] + sphi * wz[1], cphi * wx[2] + sphi * wz[2])
        hz = (-sphi * wx[0] + cphi * wz[0], -sphi * wx[1] + cphi * wz[1], -sphi * wx[2] + cphi * wz[2])
        m = _moment(out, i, pos[0], pos[1], pos[2], mz_on)  # kingpin and spin axis through the centre
        q[8 + i] = _dot(hz, m)
        if not ref and out[OUT_FZ + i] > 0.0:
            cd, sd = math.cos(st[2 * i]), math.sin(st[2 * i])
            uy = (sd * hx[0] + cd * wy[0], sd * hx[1] + cd * wy[1], sd * hx[2] + cd * wy[2])
            sy = ctl[C_SIN_TILT] if i == 0 else -ctl[C_SIN_TILT]
            c = math.sqrt(1.0 - ctl[C_SIN_TILT] ** 2)
            g = OUT_G + 3 * i
            q[i] = (sy * uy[0] + c * hz[0]) * out[g] + (sy * uy[1] + c * hz[1]) * out[g + 1] + (
                sy * uy[2] + c * hz[2]) * out[g + 2]
            q[4 + i] = _dot(wy, m)
    # rear axle A = W_RL R_y(-phi_RL); the yaw link Y = A R_x(-psi): steer and heave axis Y_z, roll axis A_x,
    # all through the axle's origin o, e along A_z and ht inboard of the RL wheel centre
    wx, wy, wz = _columns(o2)
    cphi, sphi = math.cos(st[8]), math.sin(st[8])
    ax = (cphi * wx[0] + sphi * wz[0], cphi * wx[1] + sphi * wz[1], cphi * wx[2] + sphi * wz[2])
    az = (-sphi * wx[0] + cphi * wz[0], -sphi * wx[1] + cphi * wz[1], -sphi * wx[2] + cphi * wz[2])
    sp, cp = math.sin(psi), math.cos(psi)
    k = (sp * wy[0] + cp * az[0], sp * wy[1] + cp * az[1], sp * wy[2] + cp * az[2])
    ht = ctl[C_HT]
    ox, oy, oz = p2[0] - ht * wy[0] - e * az[0], p2[1] - ht * wy[1] - e * az[1], p2[2] - ht * wy[2] - e * az[2]
    for i in range(2, 4):
        m = _moment(out, i, ox, oy, oz, mz_on)
        q[10] += _dot(k, m)
        if not ref and out[OUT_FZ + i] > 0.0:
            g = OUT_G + 3 * i
            q[2] += k[0] * out[g] + k[1] * out[g + 1] + k[2] * out[g + 2]
            q[3] += _dot(ax, m)
            pos, orn = (p2, o2) if i == 2 else (p3, o3)
            ms = _moment(out, i, pos[0], pos[1], pos[2], mz_on)
            q[4 + i] = _dot(_columns(orn)[1], ms)
    # the servos: PD on the ramp less the tyre moment, clipped; the tyre moment itself stays in the joint
    # force when the tyre loads go through the joints (it is what the actuator holds)
    kk, dt = ctl[C_K], ctl[C_DT]
    ctl[C_K] = kk + 1.0
    for j in range(3):
        rate = ctl[C_RATE + j]
        err = ctl[C_REF + j] + rate * kk * dt - st[2 * j]
        t = ctl[C_KP + j] * err + ctl[C_KD + j] * (rate - st[2 * j + 1]) - q[8 + j]
        lim = ctl[C_LIM + j]
        t = lim if t > lim else (-lim if t < -lim else t)
        out[OUT_SERVO + j] = t
        q[8 + j] = t if ref else t + q[8 + j]
    # the base: every loaded tyre's force and moment, and the drag, as one force at the drag's point
    fx, fy, fz = aero_f
    tx = ty = tz = 0.0
    if not ref:
        for i in range(4):
            if out[OUT_FZ + i] > 0.0:
                g = OUT_G + 3 * i
                fx += out[g]
                fy += out[g + 1]
                fz += out[g + 2]
                m = _moment(out, i, aero_p[0], aero_p[1], aero_p[2], mz_on)
                tx += m[0]
                ty += m[1]
                tz += m[2]
    b = OUT_BASE
    out[b], out[b + 1], out[b + 2], out[b + 3], out[b + 4], out[b + 5] = fx, fy, fz, tx, ty, tz


@njit(cache=True, forceinline=True)
def _wheel_out(out, i):
    """Wheel ``i``'s world force [N], its point [m], the aligning torque vector [N m] and Fz [N] from ``out``."""
    g, pt, m = OUT_G + 3 * i, OUT_POINT + 3 * i, OUT_MZV + 3 * i
    return ((out[g], out[g + 1], out[g + 2]), (out[pt], out[pt + 1], out[pt + 2]),
            (out[m], out[m + 1], out[m + 2]), out[OUT_FZ + i])


@njit(cache=True)
def road_from_hits(hits, road):
    """Fill ``road`` (20 = 4 x 5: contact, height [m], normal x, y, z per wheel) from ``rayTestBatch`` results
    ``hits`` of n rays per wheel, wheel after wheel: the heights and normals of the rays that hit averaged
    (the normal renormalised), contact 0 when none hit."""
    n_rays = len(hits) // 4
    for i in range(4):
        n_hit = 0
        hz = nx = ny = nz = 0.0
        for k in range(i * n_rays, (i + 1) * n_rays):
            hit = hits[k]
            if hit[0] >= 0:
                n_hit += 1
                hz += hit[3][2]
                nx += hit[4][0]
                ny += hit[4][1]
                nz += hit[4][2]
        _road_row(road, i, np.int64(n_hit), n_rays, hz, nx, ny, nz)


@njit(cache=True, forceinline=True)
def _road_row(road, i, n_hit, n_rays, hz, nx, ny, nz):
    """Wheel ``i``'s five values of ``road`` from the sums over ``n_hit`` of ``n_rays`` rays (one ray: taken
    as it is)."""
    r = 5 * i
    road[r] = 1.0 if n_hit > 0 else 0.0
    if n_hit == 0:
        road[r + 1], road[r + 2], road[r + 3], road[r + 4] = 0.0, 0.0, 0.0, 1.0
    elif n_rays == 1:
        road[r + 1], road[r + 2], road[r + 3], road[r + 4] = hz, nx, ny, nz
    else:
        u = 1.0 / math.sqrt(nx * nx + ny * ny + nz * nz)
        road[r + 1], road[r + 2], road[r + 3], road[r + 4] = hz / n_hit, nx * u, ny * u, nz * u


# The ground as the step reads it (pack_ground): a plane z = 0, or a heightfield with flat slabs (top at
# z = 0) before and after it, as fullcar_bullet.world builds them in pybullet.
GROUND_PLANE, GROUND_HEIGHTFIELD = 0.0, 1.0
(G_KIND, G_X0, G_Y0, G_DX, G_DY, G_X1, G_Y1, G_SLAB_X0, G_SLAB_X1, G_SLAB_HW, G_SIZE) = range(11)


def pack_ground(heightfield, slab_length: float, slab_half_width: float):
    """The ground of :func:`road_from_ground` as (params, grid): a plane z = 0 when ``heightfield`` is None,
    else the :class:`fullcar_bullet.world.HeightfieldSpec` as pybullet holds it, with flat slabs of
    ``slab_length`` [m] before and after it, ``slab_half_width`` [m] either side of y = 0.

    pybullet receives the heights as 32-bit floats and centres the shape on its height range
    (:func:`fullcar_bullet.world.add_heightfield`), so the grid holds the heights rounded to float32, less
    the centre of their range, plus the body's offset: the triangle corners Bullet's ray test intersects,
    to round-off. ``heightfield``: the heightfield or None (flat); ``slab_length``, ``slab_half_width``: the
    slabs' length along x and half width [m].
    """
    g = np.zeros(G_SIZE)
    if heightfield is None:
        g[G_KIND] = GROUND_PLANE
        return g, np.zeros((2, 2))
    h32 = np.asarray(heightfield.h, dtype=np.float32).astype(np.float64)
    h = np.asarray(heightfield.h, dtype=np.float64)
    grid = np.ascontiguousarray((h32 - 0.5 * (h32.max() + h32.min())) + 0.5 * (float(h.max()) + float(h.min())))
    nx, ny = grid.shape
    g[G_KIND] = GROUND_HEIGHTFIELD
    g[G_X0], g[G_Y0], g[G_DX], g[G_DY] = heightfield.x0, heightfield.y0, heightfield.dx, heightfield.dy
    g[G_X1], g[G_Y1] = heightfield.x0 + (nx - 1) * heightfield.dx, heightfield.y0 + (ny - 1) * heightfield.dy
    g[G_SLAB_X0], g[G_SLAB_X1], g[G_SLAB_HW] = g[G_X0] - slab_length, g[G_X1] + slab_length, slab_half_width
    return g, grid


@njit(cache=True)
def ground_at(g, grid, x, y):
    """(hit, height [m], unit normal x, y, z) of the ground (:func:`pack_ground`) under the point (``x``,
    ``y``) [m]: what a vertical ray finds. Bullet splits each grid cell into the triangles (i, j), (i, j+1),
    (i+1, j) and (i+1, j), (i, j+1), (i+1, j+1) (btHeightfieldTerrainShape without flipped or diamond
    edges); off the heightfield and the slabs there is no ground (hit False). ``g``, ``grid``: the packed
    ground."""
    if g[G_KIND] == GROUND_PLANE:
        return True, 0.0, 0.0, 0.0, 1.0
    if x < g[G_X0] or x > g[G_X1]:
        if g[G_SLAB_X0] <= x <= g[G_SLAB_X1] and abs(y) <= g[G_SLAB_HW]:
            return True, 0.0, 0.0, 0.0, 1.0
        return False, 0.0, 0.0, 0.0, 1.0
    if y < g[G_Y0] or y > g[G_Y1]:
        return False, 0.0, 0.0, 0.0, 1.0
    dx, dy = g[G_DX], g[G_DY]
    fi = (x - g[G_X0]) / dx
    fj = (y - g[G_Y0]) / dy
    i = min(int(math.floor(fi)), grid.shape[0] - 2)
    j = min(int(math.floor(fj)), grid.shape[1] - 2)
    u = fi - i
    w = fj - j
    if u + w <= 1.0:
        h00, h10, h01 = grid[i, j], grid[i + 1, j], grid[i, j + 1]
        sx, sy = (h10 - h00) / dx, (h01 - h00) / dy
        h = h00 + u * (h10 - h00) + w * (h01 - h00)
    else:
        h11, h10, h01 = grid[i + 1, j + 1], grid[i + 1, j], grid[i, j + 1]
        sx, sy = (h11 - h01) / dx, (h11 - h10) / dy
        h = h11 + (1.0 - u) * (h01 - h11) + (1.0 - w) * (h10 - h11)
    s = 1.0 / math.sqrt(sx * sx + sy * sy + 1.0)
    return True, h, -sx * s, -sy * s, s


@njit(cache=True)
def road_from_ground(g, grid, offsets, length, pos, orn, i, road):
    """Fill wheel ``i``'s values of ``road`` as :func:`road_from_hits` would from rays cast straight down over
    ``length`` [m] from the wheel centre ``pos`` [m], shifted by ``offsets`` [m] along the wheel's
    horizontal heading (from its orientation quaternion ``orn``), against the ground ``g``, ``grid``
    (:func:`pack_ground`): a ray hits where the ground lies within its length below its start."""
    px, py, pz = pos
    n_rays = len(offsets)
    if g[G_KIND] == GROUND_PLANE:  # every ray finds z = 0 with the normal up, wherever it starts
        n_hit = n_rays if pz - length < 0.0 < pz else 0
        _road_row(road, i, np.int64(n_hit), n_rays, 0.0, 0.0, 0.0, float(n_hit))
        return
    qx, qy, qz, qw = orn
    ax = 2.0 * (qx * qy - qw * qz)
    ay = 1.0 - 2.0 * (qx * qx + qz * qz)
    h = math.sqrt(ax * ax + ay * ay)
    hx, hy = ay / h, -ax / h  # horizontal heading = spin axis x z_world
    n_hit = 0
    hz = nx = ny = nz = 0.0
    for k in range(n_rays):
        o = offsets[k]
        hit, z, a, b, c = ground_at(g, grid, px + o * hx, py + o * hy)
        if hit and pz - length < z < pz:
            n_hit += 1
            hz += z
            nx += a
            ny += b
            nz += c
    _road_row(road, i, np.int64(n_hit), n_rays, hz, nx, ny, nz)


@njit(cache=True)
def _van_tyre(tp, i, pos, orn, vel, rot, road, omega, drive, ground_vz, side, length, slip, out):
    """Tyre ``i`` of :func:`van_core` on its values of ``road``: :func:`wheel_force`."""
    px, py, pz = pos
    qx, qy, qz, qw = orn
    vx, vy, vz = vel
    wx, wy, wz = rot
    r = 5 * i
    contact = road[r] > 0.0
    hz, nx, ny, nz = road[r + 1], road[r + 2], road[r + 3], road[r + 4]
    if not contact:
        hz, nx, ny, nz = pz - length, 0.0, 0.0, 1.0
    gx, gy, gz, fz, fx, fy, ux, uy, tq, clear, mz = wheel_force(
        tp, 1.0 if contact else 0.0, px, py, pz, qx, qy, qz, qw, vx, vy, vz, wx, wy, wz, omega,
        hz, nx, ny, nz, ground_vz, slip[i], slip[4 + i], drive, side)
    slip[i] = ux
    slip[4 + i] = uy
    out[OUT_FZ + i] = fz
    out[OUT_FX + i] = fx
    out[OUT_FY + i] = fy
    out[OUT_MZ + i] = mz
    out[OUT_CLEAR + i] = clear if contact else length - tp[R0]
    out[OUT_TQ + i] = tq
    g, pt, m = OUT_G + 3 * i, OUT_POINT + 3 * i, OUT_MZV + 3 * i
    out[g], out[g + 1], out[g + 2] = gx, gy, gz
    out[pt], out[pt + 1], out[pt + 2] = px, py, hz
    out[m], out[m + 1], out[m + 2] = mz * nx, mz * ny, mz * nz


# --------------------------------------------------------------------------------------------------------
# The wheels from the base: the van's kinematic chains (fullcar_bullet.model; every frame parallel to the
# chassis at zero joint angles) in one float array (pack_kinematics): the front struts' origins and axes in
# the chassis frame (FL, FR), the rear heave joint's origin, and the rear wheel centres in the axle frame.
(K_FL, K_FL_AXIS, K_FR, K_FR_AXIS, K_REAR, K_RL, K_RR, K_SIZE) = (0, 3, 6, 9, 12, 15, 18, 21)


def pack_kinematics(links) -> np.ndarray:
    """The constants of :func:`carrier_states` from the van's links (``links``: name -> :class:`Link` of
    :func:`fullcar_bullet.model.van_links`): the front struts' joint origins [m] and axes in the chassis
    frame, the rear heave joint's origin [m] and the rear wheel centres [m] in the axle frame. The chains it
    assumes (a prismatic strut, then steering about z and spin about y at its origin; rear heave along z,
    yaw about z, roll about x, spin about y, with the yaw and roll joints at the heave joint's origin; every
    centre of mass on its link's origin except the axle beam's) are checked, so a changed model fails here
    and not silently in the step."""
    want = {"fl_steer": (0.0, 0.0, 1.0), "fr_steer": (0.0, 0.0, 1.0), "fl_spin": (0.0, 1.0, 0.0),
            "fr_spin": (0.0, 1.0, 0.0), "rear_heave": (0.0, 0.0, 1.0), "rear_steer": (0.0, 0.0, 1.0),
            "rear_roll": (1.0, 0.0, 0.0), "rl_spin": (0.0, 1.0, 0.0), "rr_spin": (0.0, 1.0, 0.0)}
    by_joint = {lk.joint: lk for lk in links.values() if lk.joint is not None}
    for joint, axis in want.items():
        lk = by_joint[joint]
        if tuple(lk.axis) != axis:
            raise ValueError(f"the step's kinematics expect joint {joint} about {axis}, the model has {lk.axis}")
    at_parent = ("fl_steer", "fr_steer", "fl_spin", "fr_spin", "rear_steer", "rear_roll")
    if any(any(by_joint[j].origin) for j in at_parent):
        raise ValueError(f"the step's kinematics expect joints {at_parent} at their parent's origin")
    if any(any(lk.com) for lk in links.values() if lk.name not in ("rear_axle",)):
        raise ValueError("the step's kinematics expect every centre of mass but the axle's on its link origin")
    k = np.zeros(K_SIZE)
    k[K_FL:K_FL + 3], k[K_FL_AXIS:K_FL_AXIS + 3] = by_joint["fl_susp"].origin, by_joint["fl_susp"].axis
    k[K_FR:K_FR + 3], k[K_FR_AXIS:K_FR_AXIS + 3] = by_joint["fr_susp"].origin, by_joint["fr_susp"].axis
    k[K_REAR:K_REAR + 3] = by_joint["rear_heave"].origin
    k[K_RL:K_RL + 3], k[K_RR:K_RR + 3] = by_joint["rl_spin"].origin, by_joint["rr_spin"].origin
    return k


@njit(cache=True, forceinline=True)
def _qmul(a, b):
    """The quaternion product a b, (x, y, z, w) order."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)


@njit(cache=True, forceinline=True)
def _rot(c, r):
    """The columns ``c`` (x, y, z) of a rotation times the vector ``r``."""
    return (c[0][0] * r[0] + c[1][0] * r[1] + c[2][0] * r[2], c[0][1] * r[0] + c[1][1] * r[1] + c[2][1] * r[2],
            c[0][2] * r[0] + c[1][2] * r[1] + c[2][2] * r[2])


@njit(cache=True, forceinline=True)
def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@njit(cache=True, forceinline=True)
def _front_carrier(kin, k, bp, bo, cols, bv, bw, q, qd, delta, delta_d):
    """A front wheel's centre [m], its hub's orientation, the centre's velocity [m/s] and the hub's angular
    velocity [rad/s] (world frame) from the base's state and the strut (``q`` [m], ``qd`` [m/s]) and
    steering (``delta`` [rad], ``delta_d`` [rad/s]) joints; the strut's origin and axis at kin[k:k + 6]."""
    ax = _rot(cols, (kin[k + 3], kin[k + 4], kin[k + 5]))
    r = _rot(cols, (kin[k], kin[k + 1], kin[k + 2]))
    r = (r[0] + q * ax[0], r[1] + q * ax[1], r[2] + q * ax[2])
    w = _cross(bw, r)
    z = cols[2]
    h = 0.5 * delta
    return ((bp[0] + r[0], bp[1] + r[1], bp[2] + r[2]), _qmul(bo, (0.0, 0.0, math.sin(h), math.cos(h))),
            (bv[0] + w[0] + qd * ax[0], bv[1] + w[1] + qd * ax[1], bv[2] + w[2] + qd * ax[2]),
            (bw[0] + delta_d * z[0], bw[1] + delta_d * z[1], bw[2] + delta_d * z[2]))


@njit(cache=True, forceinline=False)  # out of line even when first compiled inside four_wheel_poses
def carrier_states(kin, bp, bo, bv, bw, q_fl, v_fl, q_fr, v_fr, q_h, v_h, psi, v_psi, d_fl, u_fl, d_fr, u_fr, d_r,
                   u_r):
    """The four wheels' states as :func:`van_core` reads them, from the base's and the joints' instead of
    ``getLinkStates``: per wheel FL, FR, RL, RR the centre [m], the orientation of its non-spinning carrier
    (the steering hub; the rear axle), the centre's velocity [m/s] and the carrier's angular velocity
    [rad/s], world frame. A wheel's own orientation and angular velocity are the carrier's with the spin
    about its y axis; the step needs only the spin axis and the carrier's rotation, and the spin rate from
    the joint.

    ``kin``: :func:`pack_kinematics`; ``bp``, ``bo``, ``bv``, ``bw``: the base's position [m], orientation
    (quaternion x, y, z, w), velocity [m/s] and angular velocity [rad/s] (``getBasePositionAndOrientation``,
    ``getBaseVelocity``: the chassis frame is at its centre of mass); ``q_fl``, ``v_fl``, ``q_fr``, ``v_fr``:
    the front struts [m, m/s]; ``q_h``, ``v_h``: the rear heave joint [m, m/s]; ``psi``, ``v_psi``: the rear
    axle's roll [rad, rad/s]; ``d_fl``, ``u_fl``, ``d_fr``, ``u_fr``: the front steering joints [rad, rad/s];
    ``d_r``, ``u_r``: the rear axle's steer joint [rad, rad/s].
    """
    cols = _columns(bo)
    fl = _front_carrier(kin, np.int64(K_FL), bp, bo, cols, bv, bw, q_fl, v_fl, d_fl, u_fl)
    fr = _front_carrier(kin, np.int64(K_FR), bp, bo, cols, bv, bw, q_fr, v_fr, d_fr, u_fr)
    # rear: heave along the chassis z at the roll centre, then yaw (steer) about z, then roll about x
    z = cols[2]
    r = _rot(cols, (kin[K_REAR], kin[K_REAR + 1], kin[K_REAR + 2] + q_h))
    w = _cross(bw, r)
    ps = (bp[0] + r[0], bp[1] + r[1], bp[2] + r[2])
    vs = (bv[0] + w[0] + v_h * z[0], bv[1] + w[1] + v_h * z[1], bv[2] + w[2] + v_h * z[2])
    h, g = 0.5 * d_r, 0.5 * psi
    yaw = _qmul(bo, (0.0, 0.0, math.sin(h), math.cos(h)))
    axle = _qmul(yaw, (math.sin(g), 0.0, 0.0, math.cos(g)))
    x_yaw = _columns(yaw)[0]
    wa = (bw[0] + u_r * z[0] + v_psi * x_yaw[0], bw[1] + u_r * z[1] + v_psi * x_yaw[1],
          bw[2] + u_r * z[2] + v_psi * x_yaw[2])
    ca = _columns(axle)
    d = _rot(ca, (kin[K_RL], kin[K_RL + 1], kin[K_RL + 2]))
    w = _cross(wa, d)
    rl = ((ps[0] + d[0], ps[1] + d[1], ps[2] + d[2]), axle, (vs[0] + w[0], vs[1] + w[1], vs[2] + w[2]), wa)
    d = _rot(ca, (kin[K_RR], kin[K_RR + 1], kin[K_RR + 2]))
    w = _cross(wa, d)
    rr = ((ps[0] + d[0], ps[1] + d[1], ps[2] + d[2]), axle, (vs[0] + w[0], vs[1] + w[1], vs[2] + w[2]), wa)
    return fl, fr, rl, rr


@njit(cache=True, forceinline=True)
def _wheel_pose(wheel, spin):
    """(x, y, z [m], qx, qy, qz, qw) of a wheel: its carrier's centre, and orientation turned by ``spin`` [rad]
    about y."""
    c, o = wheel[0], wheel[1]
    h = 0.5 * spin
    q = _qmul(o, (0.0, math.sin(h), 0.0, math.cos(h)))
    return c[0], c[1], c[2], q[0], q[1], q[2], q[3]


@njit(cache=True, forceinline=True)
def four_wheel_poses(kin, pos, orn, q_fl, q_fr, q_h, psi, a_fl, a_fr, a_rl, a_rr, d_fl, d_fr, d_r):
    """The four wheels' poses FL, FR, RL, RR, each (x, y, z [m], qx, qy, qz, qw), by :func:`carrier_states` from
    the base's position ``pos`` [m] and quaternion ``orn`` and the joint positions: struts ``q_fl``, ``q_fr``
    and rear heave ``q_h`` [m], the rear axle's roll ``psi`` [rad], the spins ``a_fl``, ``a_fr``, ``a_rl``,
    ``a_rr`` [rad] and the steering ``d_fl``, ``d_fr``, ``d_r`` [rad]. ``kin``: :func:`pack_kinematics`. The
    one form of this that :func:`wheel_frames`, :func:`wheel_poses` and ``bullet_api.read_state`` share."""
    zero = (0.0, 0.0, 0.0)
    fl, fr, rl, rr = carrier_states(kin, pos, orn, zero, zero, q_fl, 0.0, q_fr, 0.0, q_h, 0.0, psi, 0.0, d_fl, 0.0,
                                    d_fr, 0.0, d_r, 0.0)
    return _wheel_pose(fl, a_fl), _wheel_pose(fr, a_fr), _wheel_pose(rl, a_rl), _wheel_pose(rr, a_rr)


@njit(cache=True)
def wheel_frames(kin, base, joints, out):
    """The wheels' link frames, as ``getLinkStates`` gives them (quaternions up to their sign), for many
    states at once: out[k, i] = (x, y, z [m], qx, qy, qz, qw) of wheel i (FL, FR, RL, RR) from the base's
    pose ``base[k]`` (x, y, z [m], quaternion x, y, z, w) and the joint positions ``joints[k]`` (the struts
    and rear heave [m], the rear axle's roll, the four spins, the steering FL, FR and the rear axle's [rad]:
    the order of VanSim's ``state_j``), by :func:`carrier_states`. ``kin``: :func:`pack_kinematics`; ``out``:
    (n, 4, 7)."""
    for k in range(base.shape[0]):
        b, q = base[k], joints[k]
        poses = four_wheel_poses(kin, (b[0], b[1], b[2]), (b[3], b[4], b[5], b[6]), q[0], q[1], q[2], q[3], q[4],
                                 q[5], q[6], q[7], q[8], q[9], q[10])
        for i in range(4):
            for m in range(7):
                out[k, i, m] = poses[i][m]


@njit(cache=True)
def wheel_poses(kin, pos, orn, joints):
    """The four wheels' link frames FL, FR, RL, RR, each (x, y, z [m], qx, qy, qz, qw), of one state: what
    :func:`wheel_frames` gives for many, from the base's position ``pos`` [m] and quaternion ``orn`` and the
    joint positions ``joints`` (``getJointStates`` of VanSim's ``state_j``, as pybullet returns them: the
    struts and rear heave [m], the rear axle's roll, the spins, the steering [rad] first in each entry).
    ``kin``: :func:`pack_kinematics`."""
    return four_wheel_poses(kin, pos, orn, joints[0][0], joints[1][0], joints[2][0], joints[3][0], joints[4][0],
                            joints[5][0], joints[6][0], joints[7][0], joints[8][0], joints[9][0], joints[10][0])


# The fast step's constants in one array (pack_step: a header of the parts' start indices, then the tyre,
# the step constants, the two legs, the kinematics, the ground, the rays' offsets and the tyre sides) and its
# state in another (the steering array of pack_steer, the slip states, the outputs, and what a control block
# sets: the drive torques, the ground's vertical velocities, the drag and its point), so that a step hands
# numba three arrays instead of eleven and five tuples.
(S_TP, S_VAN, S_LEG_F, S_LEG_R, S_KIN, S_GND, S_OFFSETS, S_SIDES, S_END) = range(9)
W_CTL = 0
W_SLIP = W_CTL + C_SIZE
W_OUT = W_SLIP + 8
W_DRIVE = W_OUT + OUT_SIZE
W_GV = W_DRIVE + 4
W_AERO_F = W_GV + 4
W_AERO_P = W_AERO_F + 3
W_SIZE = W_AERO_P + 3


def pack_step(tp, van, leg_f, leg_r, kin, gnd, offsets, sides) -> tuple[np.ndarray, list[np.ndarray]]:
    """The constants of :func:`van_step_base` as one array, and the views of its parts (in the argument
    order): ``tp`` (:func:`pack_tyre`), ``van`` (:func:`pack_van`), ``leg_f``, ``leg_r``
    (:func:`lumped.models.kernels.pack_leg`), ``kin`` (:func:`pack_kinematics`), ``gnd`` (:func:`pack_ground`'s
    parameters), ``offsets`` (the rays' offsets along the heading [m]) and ``sides`` (the tyre side of each
    wheel, :func:`fullcar_bullet.tyre.side_of`)."""
    parts = [np.asarray(a, dtype=np.float64).ravel() for a in (tp, van, leg_f, leg_r, kin, gnd, offsets, sides)]
    starts = np.cumsum([S_END + 1] + [a.size for a in parts])
    packed = np.concatenate([starts.astype(np.float64)] + parts)
    return packed, [packed[int(starts[i]):int(starts[i + 1])] for i in range(len(parts))]


@njit(cache=True, forceinline=True)
def _part(packed, k):
    return packed[int(packed[k]):int(packed[k + 1])]


@njit(cache=True)
def van_step_base(packed, grid, work, q_fl, v_fl, q_fr, v_fr, q_h, v_h, psi, v_psi, w_fl, w_fr, w_rl, w_rr, d_fl,
                  u_fl, d_fr, u_fr, d_r, u_r, bp, bo, bv, bw):
    """One step of the van on the road looked up in the ground's description: :func:`carrier_states` from
    the base's and the joints' states, :func:`road_from_ground` under each wheel, then :func:`van_core`.
    Returns the eleven joint forces, the base force [N] and the base torque [N m] (about the drag's point),
    with the tyre loads included, as :func:`van_core` does.

    ``packed``: :func:`pack_step`; ``grid``: the heightfield's grid of :func:`pack_ground`; ``work``: the
    state (``W_*``: the steering array, slip states and outputs, updated in place; the block's drive torques
    [N m], ground velocities [m/s], drag [N] and its point [m]); ``q_fl``, ``v_fl``, ``q_fr``, ``v_fr``,
    ``q_h``, ``v_h``, ``psi``, ``v_psi``, ``w_fl``, ``w_fr``, ``w_rl``, ``w_rr``: as in :func:`van_core`;
    ``d_fl``, ``u_fl``, ``d_fr``, ``u_fr``, ``d_r``, ``u_r``, ``bp``, ``bo``, ``bv``, ``bw``: as in
    :func:`carrier_states` (with their units there).
    """
    # the parts' indices as int64, not constants: numba compiles a helper once per literal argument value
    tp, cfg = _part(packed, np.int64(S_TP)), _part(packed, np.int64(S_VAN))
    leg_f, leg_r = _part(packed, np.int64(S_LEG_F)), _part(packed, np.int64(S_LEG_R))
    kin, gnd = _part(packed, np.int64(S_KIN)), _part(packed, np.int64(S_GND))
    offsets, sd = _part(packed, np.int64(S_OFFSETS)), _part(packed, np.int64(S_SIDES))
    ctl, slip, out = work[W_CTL:W_CTL + C_SIZE], work[W_SLIP:W_SLIP + 8], work[W_OUT:W_OUT + OUT_SIZE]
    a, g, f, p = W_DRIVE, W_GV, W_AERO_F, W_AERO_P
    (p0, o0, v0, r0), (p1, o1, v1, r1), (p2, o2, v2, r2), (p3, o3, v3, r3) = carrier_states(
        kin, bp, bo, bv, bw, q_fl, v_fl, q_fr, v_fr, q_h, v_h, psi, v_psi, d_fl, u_fl, d_fr, u_fr, d_r, u_r)
    road = out[OUT_ROAD:OUT_ROAD + 20]
    length = cfg[VAN_RAY_LENGTH]
    # one call site with a run-time wheel index: four calls with the constants 0-3 compiled four signatures
    # (numba types a constant argument as its literal value)
    poses = ((p0, o0), (p1, o1), (p2, o2), (p3, o3))
    for i in range(4):
        road_from_ground(gnd, grid, offsets, length, poses[i][0], poses[i][1], i, road)
    # the carriers do not spin: their spin angles are zero (joint_loads turns the wheel frames back by them)
    st = (d_fl, u_fl, d_fr, u_fr, d_r, u_r, 0.0, 0.0, 0.0, 0.0)
    joint, base_f, base_t, _ = van_core(
        tp, cfg, leg_f, leg_r, q_fl, v_fl, q_fr, v_fr, q_h, v_h, psi, v_psi, w_fl, w_fr, w_rl, w_rr, st,
        p0, o0, v0, r0, p1, o1, v1, r1, p2, o2, v2, r2, p3, o3, v3, r3, road,
        (work[a], work[a + 1], work[a + 2], work[a + 3]), (work[g], work[g + 1], work[g + 2], work[g + 3]),
        (sd[0], sd[1], sd[2], sd[3]), ctl, (work[f], work[f + 1], work[f + 2]), (work[p], work[p + 1], work[p + 2]),
        slip, out)
    return joint, base_f, base_t


_F8 = types.float64
_V3, _V4, _ARR = types.UniTuple(_F8, 3), types.UniTuple(_F8, 4), types.float64[::1]
_STATES = (_ARR,) * 4 + (_F8,) * 12 + (types.UniTuple(_F8, 10),) + (_V3, _V4, _V3, _V3) * 4
_TAIL = (_V4, _V4, _V4, _ARR, _V3, _V3, _ARR, _ARR)


@lru_cache(maxsize=16)
def van_step_entry(n_rays: int):
    """The compiled :func:`van_step` (rays) for ``n_rays`` rays per wheel, as its bare entry point.

    Called through its dispatcher, numba works out the argument types (the nested tuple of the ray hits
    included) on every call, which cost more than the forces themselves (measured); the entry point takes
    the arguments as they are, so its types are fixed here once: floats, the pybullet tuples (vectors of
    3 floats, quaternions of 4, a ray hit as (int, int, float, vector, vector)), float64 arrays."""
    hit = types.Tuple((types.int64, types.int64, _F8, _V3, _V3))
    sig = _STATES + (types.UniTuple(hit, 4 * n_rays),) + _TAIL
    van_step.compile(sig)
    return van_step.overloads[sig].entry_point


@lru_cache(maxsize=1)
def wheel_poses_entry():
    """The compiled :func:`wheel_poses` as its bare entry point (see :func:`van_step_entry`): the kinematics
    array, the base's position and quaternion, and ``getJointStates``' result for the eleven joints."""
    joint = types.Tuple((_F8, _F8, types.UniTuple(_F8, 6), _F8))
    sig = (_ARR, _V3, _V4, types.UniTuple(joint, 11))
    wheel_poses.compile(sig)
    return wheel_poses.overloads[sig].entry_point


@lru_cache(maxsize=1)
def van_step_base_entry():
    """The compiled :func:`van_step_base` as its bare entry point (see :func:`van_step_entry`): three arrays,
    eighteen joint coordinates and rates, and the base's position, orientation, velocity and angular
    velocity as pybullet returns them."""
    sig = (_ARR, types.float64[:, ::1], _ARR) + (_F8,) * 18 + (_V3, _V4, _V3, _V3)
    van_step_base.compile(sig)
    return van_step_base.overloads[sig].entry_point
