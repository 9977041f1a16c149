"""The full-vehicle simulation: the van's multibody model in pybullet with suspension and tyre forces
computed every step in one compiled call.

A control block of steps (``VanSim.advance``) runs as one compiled call on pybullet's own C API
(:func:`fullcar_bullet.bullet_api.van_block`), because most of a pybullet call's cost is the Python function
around it (each query copies the whole body state and builds Python objects, each joint named costs its
joint record): per step one state query, the compiled forces, the joint torques, the base force and torque,
and ``stepSimulation``. Where the C API's client handle is not found (``bullet_api.direct_client``), the same
step runs as a Python loop of six pybullet calls besides ``stepSimulation``, the same commands in the same
order and so bit-identical:

1. ``getJointStates`` of the suspension, spin and steering joints, and the base's position, orientation and
   velocities (``getBasePositionAndOrientation``, ``getBaseVelocity``; together cheaper than the wheels'
   ``getLinkStates``, whose forward kinematics the step does itself, exactly: every frame of the van is
   parallel to the chassis at zero joint angles);
2. one compiled call, :func:`fullcar_bullet.kernels.van_step_base`, on the states unpacked from those
   queries. It finds the wheels from the base and the joints, looks the road up under each wheel where a ray
   straight down would find it (the plane z = 0, or the heightfield as Bullet triangulates it, with its flat
   slabs; several points per wheel on a heightfield), and computes every force: the struts, the rear axle
   and the anti-roll bars from the *same* characteristic objects the lumped models use (the
   ``SuspensionLeg`` of the suspension set in the packed form of the lumped kernels, the vehicle's
   ``AntiRollBar`` rates), the four tyres (:mod:`fullcar_bullet.tyre`), and the steering servos. The plain
   implementation it must match, :func:`front_strut_forces`, :func:`rear_axle_forces` and the interpreted
   tyre, stays here (the rigs use it), and the road look-up is checked against pybullet's own ray test;
3. the tyre loads as generalised forces (:func:`fullcar_bullet.kernels.joint_loads`): a force at a wheel's
   contact point acts on the multibody as J^T F, a force or torque on each joint of the wheel's chain plus
   a wrench on the base. So all eleven joint forces (struts, heave, roll, spins with the drive and
   rolling-resistance torques, steering) go in one ``setJointMotorControlArray(TORQUE_CONTROL)`` call
   (TORQUE_CONTROL lasts one step only, so it is re-sent every step), and the tyres' and the drag's wrench on
   the body in one ``applyExternalForce`` and one ``applyExternalTorque``, where one call per tyre force and
   aligning torque took nine;
4. ``stepSimulation``. The steering joints are servos, not Bullet motors: a discrete PD at half the
   deadbeat gains of the steered inertia follows the ramp from the present angles to the new targets over
   each control block (a linear interpolation of the 100 Hz driver output), with the tyre loads' moment
   about the steering axis taken off, so the steering follows its ramp as a velocity motor would and the
   tyre moments reach the body through it. An active Bullet motor puts a constraint into Bullet's solver,
   which cost 0.3-0.5x a bare step; the brakes remain friction motors (velocity motors at zero speed with
   the brake torque as their limit, sent when a control block changes them), active only while braking.

:meth:`VanSim.measure` reads the joints and the base at the sample rate (one C API state query), with the
wheels' frames from the base and the joints, and set_controls uses what it read.
:meth:`VanSim.record_samples` instead takes samples inside the loop from the states each step queries (a
ride's 500 Hz), the wheels' frames computed from the base and the joints when they are taken. With the road
looked up, nothing in Bullet touches the ground, so no ground body is built; ``docs/performance.md`` has the
measured costs of each call.

``reference_step=True`` runs the straightforward step the fast one is checked against: each tyre's force
applied at its contact point and its aligning torque on the wheel, the steering by Bullet's velocity
motors; ``Ground(ray_cast=True)`` casts pybullet rays at the world instead of looking the road up (the
four-post rig, whose posts replace the plane). The lane change with both agrees within 0.3 % of the peaks of
roll, yaw rate and lateral acceleration (``tests/test_fullcar_step.py``).

Roll steer (the vehicle's ``front.roll_steer`` and ``rear.roll_steer``, positive for understeer): at each
control block the front targets get -roll_steer_f x the front suspension roll (t_R - t_L) / track_front,
both wheels steered out of the turn; the rear axle's ``rear_steer`` joint is a servo like the front ones
whose ramp reaches -roll_steer_r x (psi + psi' T) at the end of the block of length T, psi the axle's roll
relative to the body (the axle steered into the turn), so it follows the roll with the feed-forward of the
roll rate.

Suspension kinematics and the static preload: a leg's force includes the static load at the design ride
height (``SuspensionLeg.force``), so the van starts in equilibrium at its static ride height; a scaled
spring has its own static travel (``SuspensionLeg.static_travel``) and the van starts there.

Contact: a ray (or the look-up that stands for it) hitting the ground at vertical distance d below the wheel
centre gives the radial tyre deflection r0 - d. With ``rays_per_wheel`` = n > 1 the rays are spread along
the wheel's heading over the static contact-patch length and the road heights they find are averaged (a
moving-average "enveloping" of short obstacles, as a real contact patch does; on flat ground it equals the
single ray). The tyre slip velocities are those of the contact point on the non-spinning wheel carrier (the
wheel-centre velocity plus the carrier's rotation, e.g. body roll rate, times the lever to the contact
point).
"""

from __future__ import annotations

import atexit
import math
import shutil
import struct
import tempfile
import weakref
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from fullcar_bullet import bullet_api, world
from fullcar_bullet._bullet import pb
from fullcar_bullet.kernels import (
    C_K,
    C_REF,
    C_SIZE,
    OUT_CLEAR,
    OUT_FX,
    OUT_FY,
    OUT_FZ,
    OUT_G,
    OUT_MZ,
    OUT_MZV,
    OUT_POINT,
    OUT_SERVO,
    OUT_SIZE,
    OUT_SUM_FX,
    OUT_SUM_FY,
    OUT_TRAVEL,
    W_AERO_F,
    W_AERO_P,
    W_CTL,
    W_DRIVE,
    W_GV,
    W_OUT,
    W_SIZE,
    W_SLIP,
    pack_ground,
    pack_kinematics,
    pack_steer,
    pack_step,
    pack_tyre,
    pack_van,
    van_step_base_entry,
    van_step_entry,
    wheel_frames,
    wheel_poses_entry,
)
from fullcar_bullet.model import (
    REAR_STEER_JOINT,
    SPIN_JOINTS,
    STEER_JOINTS,
    SUSPENSION_JOINTS,
    WHEEL_LINKS,
    FrontGeometry,
    MassSplit,
    RearGeometry,
    VanGeometry,
    static_wheel_loads,
)
from fullcar_bullet.tyre import MagicFormulaTyre, side_of
from fullcar_bullet.urdf import check_urdf, links_for, urdf_text
from lumped.errors import SimulationError
from lumped.models.kernels import pack_leg
from lumped.vehicle.characteristics import AntiRollBar, SuspensionLeg
from lumped.vehicle.description import GRAVITY, Vehicle
from lumped.vehicle.suspension_set import SuspensionSet

AIR_DENSITY = 1.225  # kg/m^3, ISO 2533 standard atmosphere at sea level
# Steering motors: pybullet VELOCITY_CONTROL at the rate that reaches the target angle at the end of each
# control block; the torque limit [N m] is far above what the tyres need (aligning torque and the moments
# of Fx and Fy about the steering axis, a few hundred N m at most).
STEER_MOTOR_FORCE = 5000.0
# Torque limit [N m] of the rear roll-steer motor: far above the yaw moments on the axle (aligning
# torques and left/right drag differences, a few hundred N m), so the roll steer is kinematic.
REAR_STEER_MOTOR_FORCE = 20000.0
# Ray length below the wheel centre beyond the unloaded radius [m].
RAY_MARGIN = 0.15
# The flat slabs before and after a heightfield: length along x [m] and half width [m].
SLAB_LENGTH = 2000.0
SLAB_HALF_WIDTH = 60.0
# Columns of the rows VanSim.record_samples writes (Samples.rows): the time [s]; the sprung CG's position
# [m], quaternion (x, y, z, w), velocity [m/s] and angular velocity [rad/s] in the world frame; the joint
# positions in state_j's order (struts and rear heave [m], rear axle roll, spins, steering FL, FR and rear
# [rad]); the drag force x, y [N] of the block; the compiled step's outputs of the step before
# (kernels.OUT_FZ .. OUT_SUM_FY: Fz, Fx, Fy, Mz, clearance, travel, the sums of the tyres' world Gx, Gy).
ROW_T, ROW_POS, ROW_ORN, ROW_VEL, ROW_OMG, ROW_JOINTS, ROW_AERO, ROW_OUT = 0, 1, 4, 8, 11, 14, 25, 27
ROW_SIZE = ROW_OUT + OUT_SUM_FY + 1
assert ROW_OUT == bullet_api.SAMPLE_HEAD  # the compiled block (bullet_api.van_block) writes the same rows
ROW_BYTES, OUT_AT = 8 * ROW_SIZE, 8 * ROW_OUT  # a row's bytes, and where the outputs start
# what VanSim.advance sets in the step's state array per block, packed as doubles at these byte offsets: the
# steering ramp (start angles, rates, step count: C_REF .. C_K) and the drive torques, ground velocities and
# drag with its point (W_DRIVE .. W_SIZE)
_PACK_RAMP, _RAMP_AT = struct.Struct(f"@{C_K + 1 - C_REF}d").pack_into, 8 * (W_CTL + C_REF)
_PACK_BLOCK, _BLOCK_AT = struct.Struct(f"@{W_SIZE - W_DRIVE}d").pack_into, 8 * W_DRIVE
assert C_K + 1 - C_REF == 7 and W_SIZE - W_DRIVE == 14


@dataclass(frozen=True)
class Ground:
    """What the van drives on: ``heightfield`` None for a flat plane at z = 0, else a
    :class:`~fullcar_bullet.world.HeightfieldSpec` with flat slabs (top at z = 0) before and after it;
    ``friction`` is the Magic Formula's lambda_mu [-]. The step looks the road up in this description (what
    a ray straight down finds); ``ray_cast`` True makes it cast pybullet rays instead, for a world whose
    ground is changed after the set-up (the four-post rig replaces the plane by moving posts)."""

    heightfield: world.HeightfieldSpec | None = None
    friction: float = 1.0
    ray_cast: bool = False


@dataclass
class Measurement:
    """The van's state at one instant (SI units, radians; world frame x, y, z). Roll and pitch rates are
    about the body axes (what a body-fixed gyro reads), the yaw rate about the vertical; roll, pitch, yaw
    are ZYX Euler angles; ax, ay are the whole-vehicle CG accelerations (tyre and drag forces / mass) in the
    horizontal heading frame (ISO 8855 intermediate axes). Rear travel is at the spring seats, as the half
    car's travel_L/R."""

    t: float
    position: tuple[float, float, float]       # sprung-mass CG [m]
    orientation: tuple[float, float, float, float]  # quaternion x, y, z, w
    roll: float
    pitch: float
    yaw: float
    roll_rate: float
    pitch_rate: float
    yaw_rate: float
    velocity: tuple[float, float, float]       # sprung-mass CG [m/s], world
    speed: float                               # horizontal [m/s]
    ax: float
    ay: float
    steer: tuple[float, float]                 # actual road-wheel angles FL, FR [rad]
    Fz: tuple[float, ...]
    Fx: tuple[float, ...]
    Fy: tuple[float, ...]
    travel: tuple[float, ...]                  # FL, FR wheel travel; RL, RR at the spring seats [m]
    wheel_lift: tuple[float, ...]              # 1.0 without contact
    clearance: tuple[float, ...]               # lowest tyre point above the road [m] (< 0: deflected)
    wheel_poses: tuple[tuple[float, ...], ...]  # 4 x (x, y, z, qx, qy, qz, qw)
    rear_steer: float = 0.0                    # rear axle yaw relative to the body (roll steer) [rad]


class Samples:
    """The van's state every ``every`` physics steps, written by :meth:`VanSim.advance` inside its step loop
    from the states the loop queries anyway (:meth:`VanSim.record_samples`): one row of ``ROW_SIZE`` floats per
    sample (columns ``ROW_*``), ``rows[:n]`` not yet taken (:meth:`VanSim.take_samples`). ``latest`` is (t [s],
    CG position [m], quaternion (x, y, z, w), CG velocity [m/s]) of the newest sample taken at the end of a
    block (or the start), what a driver reads before the next block.

    ``every``: physics steps per sample; ``capacity``: rows allocated (doubled when full).
    """

    # a row's first ROW_OUT values are packed from a tuple (numpy's assignment of a tuple cost 2 us a row), the
    # step's outputs copied as bytes
    _pack = struct.Struct(f"@{ROW_OUT}d").pack_into

    def __init__(self, every: int, capacity: int = 256):
        self.every = int(every)
        self.n = 0
        self.latest = None
        self._alloc(np.empty((capacity, ROW_SIZE)))

    def _alloc(self, rows: np.ndarray) -> None:
        self.rows, self.capacity = rows, rows.shape[0]
        self.bytes = memoryview(rows).cast("B")

    def grow(self) -> None:
        """Double the rows allocated (the rows written are kept)."""
        self._alloc(np.concatenate([self.rows, np.empty_like(self.rows)]))


# What a van's set-up derives from its vehicle alone, kept while that (frozen) Vehicle object lives: a fishhook
# builds twelve vans of one vehicle, a worker runs many tasks on one, and the links and the URDF file cost
# about a third of a van's set-up. Keyed by the object's id, checked by a weak reference.
_DERIVED: dict[int, tuple] = {}
_URDF_FILES: dict[str, Path] = {}  # URDF text -> a file holding it (in a folder removed at exit)


def _derived(vehicle: Vehicle) -> dict:
    key = id(vehicle)
    hit = _DERIVED.get(key)
    if hit is not None and hit[0]() is vehicle:
        return hit[1]

    def forget(ref, key=key):
        if key in _DERIVED and _DERIVED[key][0] is ref:
            del _DERIVED[key]

    data: dict = {}
    _DERIVED[key] = (weakref.ref(vehicle, forget), data)
    return data


def van_links_of(vehicle: Vehicle) -> tuple:
    """The van model's links of ``vehicle`` (:func:`fullcar_bullet.urdf.links_for`), computed once per vehicle
    object (treat them as read-only).

    ``vehicle``: the vehicle in its load state.
    """
    data = _derived(vehicle)
    if "links" not in data:
        data["links"] = tuple(links_for(vehicle, "van"))
    return data["links"]


def van_urdf_text(vehicle: Vehicle) -> str:
    """The van's URDF document (:func:`fullcar_bullet.urdf.urdf_text`), computed once per vehicle object.

    ``vehicle``: the vehicle in its load state.
    """
    data = _derived(vehicle)
    if "urdf" not in data:
        data["urdf"] = urdf_text(vehicle)
    return data["urdf"]


def _van_urdf(vehicle: Vehicle) -> Path:
    """A file holding the van's URDF (the same text, the same file), written once per process."""
    text = van_urdf_text(vehicle)
    path = _URDF_FILES.get(text)
    if path is None or not path.is_file():
        folder = _URDF_FILES.get("")
        if folder is None or not folder.is_dir():
            folder = _URDF_FILES[""] = Path(tempfile.mkdtemp(prefix="suspopt_urdf_"))
            atexit.register(shutil.rmtree, folder, True)
        path = folder / f"van_{len(_URDF_FILES)}.urdf"
        path.write_text(text)
        _URDF_FILES[text] = path
    return path


def front_strut_forces(leg: SuspensionLeg, bar: AntiRollBar, geo: FrontGeometry):
    """f(q_l, qd_l, q_r, qd_r) -> (Q_l, Q_r, travel_l, travel_r): generalised forces [N] on the two
    front strut joints from their coordinates [m] and rates [m/s].

    The legs are wheel-referred: travel = q cos(tilt), and the leg force F (spring, stops, damper, with the
    static preload; SuspensionLeg.force) plus the bar's +-k (travel_l - travel_r) acts on the joint as
    -F cos(tilt) (virtual work). The bar is linear: AntiRollBar.force(d) = rate d.

    ``leg``: the wheel-referred front suspension leg; ``bar``: the front anti-roll bar; ``geo``: the front
    geometry (strut tilt).
    """
    ct = geo.travel_per_q
    force, k = leg.force, bar.rate

    def forces(ql, vl, qr, vr):
        tl, tr = ql * ct, qr * ct
        farb = k * (tl - tr)
        return (-(force(tl, vl * ct) + farb) * ct, -(force(tr, vr * ct) - farb) * ct, tl, tr)

    return forces


def rear_axle_forces(leg: SuspensionLeg, bar: AntiRollBar, geo: RearGeometry):
    """f(q_h, qd_h, psi, psid) -> (Q_heave, Q_roll, travel_l, travel_r): generalised force [N] on the heave
    joint and torque [N m] on the axle's roll joint, from heave [m], relative roll [rad] and their rates.

    Seats at +-ys, dampers at +-yd, both at height e below the roll axis (RearGeometry): a seat's travel is
    q_h +- ys sin(psi) + e (cos(psi) - 1), its Jacobian d(travel)/d(psi) = +-ys cos(psi) - e sin(psi); the
    elastic part (spring and stops, SuspensionLeg.elastic_force, and the bar) acts at the seats, the damper
    (SuspensionLeg.damper.force) at the mounts. The same function drives the van and the half-car rig.

    ``leg``: the rear suspension leg (one side); ``bar``: the rear anti-roll bar; ``geo``: the rear geometry
    (seat and damper tracks, mount height).
    """
    ys, yd, e = geo.spring_half_track, geo.damper_half_track, geo.mount_dz
    elastic, damper, k = leg.elastic_force, leg.damper.force, bar.rate
    sin, cos = math.sin, math.cos

    def forces(qh, vh, psi, vpsi):
        sp, cp = sin(psi), cos(psi)
        drop = e * (cp - 1.0)
        tl, tr = qh + ys * sp + drop, qh - ys * sp + drop
        jl, jr = ys * cp - e * sp, -ys * cp - e * sp
        dl, dr = yd * cp - e * sp, -yd * cp - e * sp
        farb = k * (tl - tr)
        el, er = elastic(tl) + farb, elastic(tr) - farb
        fdl, fdr = damper(vh + dl * vpsi), damper(vh + dr * vpsi)
        return -(el + er + fdl + fdr), -(el * jl + er * jr + fdl * dl + fdr * dr), tl, tr

    return forces


def _steered_inertia(links: dict, root: str) -> float:
    """Moment of inertia [kg m^2] about the steering axis (the z axis through the joint's origin) of the
    subtree from link ``root`` (the hub with its wheel, or the rear axle's yaw link with the axle and its
    wheels), at zero joint angles: what the steering servo turns. ``links``: the van's links by name."""
    total, stack = 0.0, [(root, 0.0, 0.0)]
    while stack:
        name, x, y = stack.pop()
        lk = links[name]
        cx, cy = x + lk.com[0], y + lk.com[1]
        total += lk.inertia[2] + lk.mass * (cx * cx + cy * cy)
        stack += [(ch.name, x + ch.origin[0], y + ch.origin[1]) for ch in links.values() if ch.parent == name]
    return total


def euler_from_quaternion(q) -> tuple[float, float, float]:
    """(roll, pitch, yaw) [rad], ZYX convention (yaw about z, then pitch about y, then roll about x).

    ``q``: unit quaternion (x, y, z, w), pybullet's order.
    """
    x, y, z, w = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = 2.0 * (w * y - z * x)
    pitch = math.asin(1.0 if s > 1.0 else -1.0 if s < -1.0 else s)
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def _rotate_inverse(q, v):
    """v expressed in the frame of quaternion q (R^T v)."""
    x, y, z, w = q
    # rotation matrix rows
    r00, r01, r02 = 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)
    r10, r11, r12 = 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)
    r20, r21, r22 = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
    return (r00 * v[0] + r10 * v[1] + r20 * v[2], r01 * v[0] + r11 * v[1] + r21 * v[2],
            r02 * v[0] + r12 * v[1] + r22 * v[2])


def _wheel_out(out, i: int):
    """Wheel ``i``'s world-frame tyre force [N], its point [m], the aligning torque vector [N m] and Fz [N]
    from the step's outputs ``out`` (fullcar_bullet.kernels.OUT_*)."""
    g, pt, m = OUT_G + 3 * i, OUT_POINT + 3 * i, OUT_MZV + 3 * i
    return (tuple(out[g:g + 3].tolist()), tuple(out[pt:pt + 3].tolist()), tuple(out[m:m + 3].tolist()),
            float(out[OUT_FZ + i]))


class VanSim:
    """The van in a pybullet world, ready to step.

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle description (the model, its URDF and every force law come from it).
    suspension : SuspensionSet
        Spring/damper variants and scale factors of both axles.
    dt : float
        Physics step [s].
    ground : Ground
        Flat plane or heightfield, and the road friction scale.
    start : (x, y, yaw)
        Initial sprung-CG position [m] and heading [rad]; the van starts on flat ground.
    speed : float
        Initial forward speed [m/s] (wheels spinning to match).
    yaw_rate : float
        Initial yaw rate [rad/s] (for starts on a circle).
    steer : (float, float)
        Initial road-wheel angles FL, FR [rad].
    urdf : path, optional
        A URDF to use instead of generating one; it is checked against ``vehicle`` first.
    rays_per_wheel : int
        Rays per wheel (1 on a plane; 3-7 for enveloping on a heightfield).
    aligning_torque : bool
        Apply the tyres' aligning torque (default). False leaves it out, for studies of its effect.
    load_state : str, optional
        One of the vehicle file's load states (None: the state ``vehicle`` is in). Masses, CG and inertias
        of the model are that state's; the springs keep the design ride height, so the van starts at the
        state's own static ride height.
    reference_step : bool
        The straightforward step the fast one is checked against: each tyre's force applied at its contact
        point and its aligning torque on the wheel (nine pybullet calls a step), the steering driven by
        Bullet's velocity motors. False (default): the tyre loads as joint forces and one base wrench, the
        steering by servos (:func:`fullcar_bullet.kernels.joint_loads`).
    """

    def __init__(self, vehicle: Vehicle, suspension: SuspensionSet, dt: float, ground: Ground | None = None,
                 start=(0.0, 0.0, 0.0), speed: float = 0.0, yaw_rate: float = 0.0, steer=(0.0, 0.0),
                 urdf: str | Path | None = None, rays_per_wheel: int = 1, aligning_torque: bool = True,
                 load_state: str | None = None, reference_step: bool = False):
        vehicle = vehicle.with_load_state(load_state)
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and 0.0 < dt <= 0.01):
            raise ValueError(f"dt must be a step in seconds in (0, 0.01], got {dt!r}")
        if not (isinstance(rays_per_wheel, int) and 1 <= rays_per_wheel <= 15):
            raise ValueError(f"rays_per_wheel must be an integer in 1..15, got {rays_per_wheel!r}")
        ground = ground or Ground()
        if not (math.isfinite(ground.friction) and ground.friction > 0.0):
            raise ValueError(f"road friction scale must be positive, got {ground.friction!r}")
        self.vehicle, self.suspension, self.dt, self.ground = vehicle, suspension, float(dt), ground
        self.geometry = VanGeometry.from_vehicle(vehicle)
        self.masses = MassSplit.from_vehicle(vehicle, self.geometry)
        self.front_leg = suspension.front_leg(vehicle)
        self.rear_leg = suspension.rear_leg(vehicle)
        self.front_arb = vehicle.front.anti_roll_bar
        self.rear_arb = vehicle.rear.anti_roll_bar
        self.tyre = MagicFormulaTyre.from_vehicle_tyre(vehicle.tyre)
        self.rays_per_wheel = rays_per_wheel
        self.aligning_torque = bool(aligning_torque)
        self.reference_step = bool(reference_step)
        self.t = 0.0
        self.steps = 0
        self.cid = world.connect(self.dt)
        try:
            self._setup(urdf, start, speed, yaw_rate, steer)
        except BaseException:
            world.disconnect(self.cid)
            raise

    # ------------------------------------------------------------------------------------------------
    def _setup(self, urdf, start, speed, yaw_rate, steer):
        v, geo = self.vehicle, self.geometry
        links = van_links_of(v)
        hf = self.ground.heightfield
        if not self.ground.ray_cast:
            # the step looks the road up itself (kernels.road_from_ground); nothing in Bullet touches the
            # ground (the van has no collision shapes), so no ground body is built: a heightfield's set-up
            # took a tenth of a 20 s ride run, even the plane's a third of a lane change's set-up
            self.ground_id = None
        elif hf is None:
            self.ground_id = world.add_plane(self.cid)
        else:
            self.ground_id = world.add_heightfield(self.cid, hf)
            world.add_flat_slab(self.cid, hf.x0 - SLAB_LENGTH, hf.x0, SLAB_HALF_WIDTH)
            world.add_flat_slab(self.cid, hf.x1, hf.x1 + SLAB_LENGTH, SLAB_HALF_WIDTH)
        loads = static_wheel_loads(v)
        self.static_loads = loads
        s0f = self.front_leg.static_travel(v.front_spring_static_load)
        s0r = self.rear_leg.static_travel(v.rear_spring_static_load)
        self.static_travel = (s0f, s0r)
        # body pose at the static ride height of this suspension set (small angles)
        l, a_s = v.geometry.wheelbase, geo.front.x
        z_cg = geo.cg_height - (s0f * (l - a_s) + s0r * a_s) / l
        pitch = (s0f - s0r) / l
        x0, y0, yaw0 = (float(c) for c in start)
        orn = pb.getQuaternionFromEuler([0.0, pitch, yaw0])
        if urdf is None:
            path = _van_urdf(v)
        else:
            path = Path(urdf)
            check_urdf(path, v)
        self.model = world.load_model(self.cid, str(path), links, (x0, y0, z_cg), orn, spin_joints=SPIN_JOINTS)
        m = self.model
        self.body = m.body
        self.susp_j = [m.index(n) for n in SUSPENSION_JOINTS]
        self.steer_j = [m.index(n) for n in STEER_JOINTS]
        self.rear_steer_j = m.index(REAR_STEER_JOINT)
        self.spin_j = [m.index(n) for n in SPIN_JOINTS]
        self.wheel_l = [m.index(n.replace("_wheel", "_spin")) for n in WHEEL_LINKS]  # link index == joint
        self.torque_j = self.susp_j + self.spin_j + self.steer_j + [self.rear_steer_j]
        self.total_mass = sum(lk.mass for lk in links)
        # initial joint positions and velocities
        c = math.cos(geo.front.tilt)
        pb.resetJointState(self.body, self.susp_j[0], s0f / c, 0.0, physicsClientId=self.cid)
        pb.resetJointState(self.body, self.susp_j[1], s0f / c, 0.0, physicsClientId=self.cid)
        pb.resetJointState(self.body, self.susp_j[2], s0r, 0.0, physicsClientId=self.cid)
        for j, a in zip(self.steer_j, steer):
            pb.resetJointState(self.body, j, float(a), 0.0, physicsClientId=self.cid)
        cy, sy = math.cos(yaw0), math.sin(yaw0)
        pb.resetBaseVelocity(self.body, [speed * cy, speed * sy, 0.0], [0.0, 0.0, yaw_rate], physicsClientId=self.cid)
        # wheel spin matching each wheel centre's forward speed (with the yaw rate on a circle)
        self.rolling_radius = [v.tyre.unloaded_radius - fz / v.tyre.vertical_stiffness / 3.0 for fz in loads]
        for i, (cx, cyy, _) in enumerate(geo.wheel_centres()):
            # velocity of the wheel centre in the body frame: (speed - r*y, r*x)
            vxw, vyw = speed - yaw_rate * cyy, yaw_rate * cx
            ang = steer[i] if i < 2 else 0.0
            v_fwd = vxw * math.cos(ang) + vyw * math.sin(ang)
            pb.resetJointState(self.body, self.spin_j[i], 0.0, v_fwd / self.rolling_radius[i],
                               physicsClientId=self.cid)
        # (steps, base position, orientation, velocity, angular velocity, joint states) as measure() read them:
        # set_controls and the next advance's first step use them instead of asking again
        self._measured = None
        # the step's state in one array (fullcar_bullet.kernels.W_*), with views of its parts: the carcass
        # deflections ux (4), uy (4) [m] of the relaxation model and the outputs of the last step (OUT_*)
        self._work = np.zeros(W_SIZE)
        self._work_bytes = memoryview(self._work).cast("B")
        self._slip = self._work[W_SLIP:W_SLIP + 8]
        self._out = self._work[W_OUT:W_OUT + OUT_SIZE]
        self.samples: Samples | None = None  # record_samples
        # the energy budget of the plausibility guard (see _check_plausible): the start's kinetic energy
        self.start_z = z_cg
        self._inertias = (v.mass.sprung_roll_inertia, v.mass.sprung_pitch_inertia, v.mass.sprung_yaw_inertia)
        self.start_energy = 0.5 * self.total_mass * (speed * speed) + 0.5 * v.mass.sprung_yaw_inertia * yaw_rate ** 2
        self.steer_to = [float(steer[0]), float(steer[1])]
        self.drive_force = 0.0
        self.brake_force = 0.0
        self._brakes = None  # the brake torques [N m] the spin joints' motors were last set to
        self._brake_force = None  # the brake force [N] they were last computed from
        self.aero_force = (0.0, 0.0, 0.0)
        self.aero_point = (x0, y0, z_cg)
        # outputs of the last step
        self.last_Fz = list(loads)
        self.last_Fx = [0.0] * 4
        self.last_Fy = [0.0] * 4
        self.last_Mz = [0.0] * 4
        self.last_travel = [s0f, s0f, s0r, s0r]
        self.last_clearance = [-fz / v.tyre.vertical_stiffness for fz in loads]
        self.last_force = (0.0, 0.0)
        # before the first step the outputs are the start's (a sample at t = 0 reads them from _out)
        out = self._out
        out[OUT_FZ:OUT_FZ + 4], out[OUT_TRAVEL:OUT_TRAVEL + 4] = loads, self.last_travel
        out[OUT_CLEAR:OUT_CLEAR + 4] = self.last_clearance
        self._prepare_rays()
        self._const = self._loop_constants({lk.name: lk for lk in links})

    def _prepare_rays(self):
        v, n = self.vehicle, self.rays_per_wheel
        # one spread for all wheels: the mean of the four wheels' static contact half-lengths
        h = 0.25 * (v.tyre_contact_length("front") + v.tyre_contact_length("rear"))
        self.ray_offsets = (0.0,) if n == 1 else tuple(h * (2.0 * k / (n - 1) - 1.0) for k in range(n))
        self.ray_length = v.tyre.unloaded_radius + RAY_MARGIN

    def _loop_constants(self, links: dict) -> SimpleNamespace:
        """Everything the step loop reads, computed once (attribute look-ups cost ~25 % of the RTF);
        ``links``: the van's links by name."""
        v, geo = self.vehicle, self.geometry
        rg = geo.rear
        fb = v.driveline.brake_balance_front
        rr = self.rolling_radius
        driven = (0, 1) if v.driveline.driven_axle == "front" else (2, 3)
        ray_cast = self.ground.ray_cast
        gnd, grid = pack_ground(self.ground.heightfield, SLAB_LENGTH, SLAB_HALF_WIDTH)
        sides = tuple(side_of(v.tyre.magic_formula, left) for left in (True, False, True, False))
        # the constants in one array and the state in another (fullcar_bullet.kernels.pack_step, W_*): the step
        # hands numba three arrays; the views are what the ray-cast step and the tests read
        packed, (tp, van, leg_f, leg_r, kin, gnd, offsets, _) = pack_step(
            pack_tyre(v, self.dt, self.ground.friction),
            pack_van(geo.front.travel_per_q, self.front_arb.rate, rg.spring_half_track, rg.damper_half_track,
                     rg.mount_dz, self.rear_arb.rate, self.ray_length),
            pack_leg(self.front_leg), pack_leg(self.rear_leg), pack_kinematics(links), gnd,
            np.array(self.ray_offsets), sides)
        steer = self._work[W_CTL:W_CTL + C_SIZE]
        steer[:] = pack_steer(self.dt, (_steered_inertia(links, "fl_hub"), _steered_inertia(links, "fr_hub"),
                                        _steered_inertia(links, "rear_yaw")),
                              (STEER_MOTOR_FORCE, STEER_MOTOR_FORCE, REAR_STEER_MOTOR_FORCE), self.aligning_torque,
                              rg.half_track, geo.front.tilt, self.reference_step)
        state_j = self.susp_j + self.spin_j + self.steer_j + [self.rear_steer_j]
        # the fast step's blocks compiled whole on pybullet's C API (fullcar_bullet.bullet_api), where its client
        # handle is found and checks; else (and for rays or the reference step) the Python loop
        direct = None if ray_cast or self.reference_step else bullet_api.direct_client(self.cid, self.body, state_j)
        return SimpleNamespace(
            direct=direct, index=bullet_api.joint_indices(self.cid, self.body, state_j), scratch=np.zeros(9),
            read_state=bullet_api.read_state_entry() if direct is not None else None,
            van_block=bullet_api.van_block_entry() if direct is not None else None,
            addresses=np.zeros(2, dtype=np.int64), no_rows=np.zeros((1, ROW_SIZE)), state=np.zeros(bullet_api.S_SIZE),
            ray_cast=ray_cast, ground=gnd, grid=grid, ray_offsets=offsets, packed=packed, kinematics=kin,
            state_j=state_j, torque_j=self.torque_j,
            wheel_l=self.wheel_l, spin_j=self.spin_j, steer=steer,
            reference=self.reference_step, motor_j=self.steer_j + [self.rear_steer_j] + self.spin_j,
            steer_state_j=self.steer_j + [self.rear_steer_j, self.susp_j[3]],
            roll_steer=(v.front.roll_steer, v.rear.roll_steer), track_front=v.geometry.track_front,
            van=van, leg_f=leg_f, leg_r=leg_r,
            van_step=van_step_entry(self.rays_per_wheel) if ray_cast else van_step_base_entry(),
            wheel_poses=None if direct is not None else wheel_poses_entry(),  # the fallback's (VanSim._state)
            tyre_params=tp, sides=sides, mz_on=self.aligning_torque,
            brake_share=[0.5 * fb * rr[0], 0.5 * fb * rr[1], 0.5 * (1.0 - fb) * rr[2], 0.5 * (1.0 - fb) * rr[3]],
            drive_share=[0.5 * rr[i] if i in driven else 0.0 for i in range(4)],
            n_rays=self.rays_per_wheel, ray_length=self.ray_length)

    def close(self):
        world.disconnect(self.cid)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # ------------------------------------------------------------------------------------------------
    def set_controls(self, steer_left: float, steer_right: float, drive_force: float, brake_force: float,
                     update_aero: bool = True):
        """Targets for the next ``advance``: road-wheel angles [rad] FL, FR (reached linearly at the end of
        the next block), total drive force [N] at the driven wheels (split equally: open differential) and total
        brake force [N] (split by the brake balance). The aerodynamic drag at the CG is updated from the
        current velocity.

        ``steer_left``, ``steer_right``: road-wheel angle targets FL, FR [rad] (clipped to the steering's
        maximum); ``drive_force``: total drive force [N] (>= 0); ``brake_force``: total brake force [N] (>= 0);
        ``update_aero``: False keeps the previous aerodynamic drag force.
        """
        mx = self.vehicle.steering.max_road_wheel_angle
        self.steer_to = [max(-mx, min(mx, float(steer_left))), max(-mx, min(mx, float(steer_right)))]
        self.drive_force = max(0.0, float(drive_force))
        self.brake_force = max(0.0, float(brake_force))
        if update_aero:
            if self._measured is not None and self._measured[0] == self.steps:  # measure() read them
                pos, vel = self._measured[1], self._measured[3]
            else:
                pos, _ = pb.getBasePositionAndOrientation(self.body, physicsClientId=self.cid)
                vel, _ = pb.getBaseVelocity(self.body, physicsClientId=self.cid)
            vx, vy = vel[0], vel[1]
            k = -0.5 * AIR_DENSITY * self.vehicle.aero.drag_area * math.hypot(vx, vy)
            self.aero_force = (k * vx, k * vy, 0.0)
            self.aero_point = pos

    def advance(self, n: int, ground_velocity=None):
        """Advance ``n`` physics steps with the current controls (the hot loop; see the module docstring).

        The steering follows a linear ramp from where it is to its targets in exactly ``n`` steps: the
        servos of the compiled step track it (Bullet's velocity motors at the ramp's rate with
        ``reference_step``; one pybullet call per block either way).
        ``ground_velocity`` (4 vertical velocities [m/s] of the surfaces under the wheels) is for rigs whose
        "road" moves; on a road it is zero.
        """
        cid, body = self.cid, self.body
        dt = self.dt
        c = self._const
        # the steering ramps from the present angles to the targets over this block (the servos of
        # kernels.steer_torques follow the ramp); the wheels' brakes are friction torques, velocity motors set
        # once per block (held at zero speed with the brake torque as their limit, solved implicitly by
        # Bullet: the wheels lock without chatter; a motor with zero torque costs nothing, an active one
        # costs Bullet's constraint solver, about 0.3-0.5x a bare step)
        measured = self._measured if self._measured is not None and self._measured[0] == self.steps else None
        if measured is not None:  # measure() read them at this step
            fl, fr, rs, psi0, vpsi0 = measured[6]
        else:
            st = pb.getJointStates(body, c.steer_state_j, physicsClientId=cid)
            fl, fr, rs, (psi0, vpsi0) = st[0][0], st[1][0], st[2][0], st[3][:2]
        eps_f, eps_r = c.roll_steer
        block = n * dt
        # roll steer: the front wheels out of the turn by eps_f x suspension roll, the rear axle into it
        d_front = -eps_f * (self.last_travel[1] - self.last_travel[0]) / c.track_front
        rate = [(self.steer_to[0] + d_front - fl) / block, (self.steer_to[1] + d_front - fr) / block,
                (-eps_r * (psi0 + vpsi0 * block) - rs) / block]
        bf = self.brake_force
        if c.reference:  # Bullet's velocity motors drive the steering
            brakes = [f * bf for f in c.brake_share]
            pb.setJointMotorControlArray(body, c.motor_j, pb.VELOCITY_CONTROL, targetVelocities=rate + [0.0] * 4,
                                         forces=[STEER_MOTOR_FORCE] * 2 + [REAR_STEER_MOTOR_FORCE] + brakes,
                                         physicsClientId=cid)
        elif bf != self._brake_force:  # the brake torques follow from the force: unchanged with it
            brakes = [f * bf for f in c.brake_share]
            if brakes != self._brakes:  # the motors keep their setting: sent only when it changes
                pb.setJointMotorControlArray(body, c.spin_j, pb.VELOCITY_CONTROL, targetVelocities=[0.0] * 4,
                                             forces=brakes, physicsClientId=cid)
                self._brakes = brakes
            self._brake_force = bf
        # what the block sets for the compiled step, each part in one assignment: the steering ramp (start
        # angles, rates, step count), the drive torques on the driven wheels (open differential), the ground's
        # vertical velocities (4, [m/s]; rigs whose "road" moves, zero on a road), the drag and its point
        work, wb = self._work, self._work_bytes
        _PACK_RAMP(wb, _RAMP_AT, fl, fr, rs, *rate, 0.0)  # packed as doubles: numpy's tuple assignment cost more
        d = self.drive_force
        aero_f, aero_p = self.aero_force, self.aero_point
        gv = (0.0, 0.0, 0.0, 0.0) if ground_velocity is None else ground_velocity
        s0, s1, s2, s3 = c.drive_share
        _PACK_BLOCK(wb, _BLOCK_AT, s0 * d, s1 * d, s2 * d, s3 * d, *gv, *aero_f, *aero_p)
        if c.direct is not None:
            self._advance_direct(n)
        elif c.ray_cast or c.reference:
            self._advance_general(n)
        else:
            # --- the hot loop: locals only, positional pybullet arguments (engine notes 3.3) ----------------
            get_joints, get_base, get_velocity = pb.getJointStates, pb.getBasePositionAndOrientation, pb.getBaseVelocity
            set_motors, apply_force, apply_torque, step = (pb.setJointMotorControlArray, pb.applyExternalForce,
                                                           pb.applyExternalTorque, pb.stepSimulation)
            TORQUE, WORLD = pb.TORQUE_CONTROL, pb.WORLD_FRAME
            state_j, torque_j, van, packed, grid = c.state_j, c.torque_j, c.van_step, c.packed, c.grid
            # the first step's states: what measure() read at this step, if it did
            ahead = None if measured is None else measured[1:6]
            s0, take, every, due = self._sampling()
            for j in range(n):
                if ahead is None:
                    js = get_joints(body, state_j, cid)
                    bp, bo = get_base(body, cid)
                    bv, bw = get_velocity(body, cid)
                else:
                    bp, bo, bv, bw, js = ahead
                    ahead = None
                if j == due:  # record_samples: the state after the step before
                    take(s0 + j, js, bp, bo, bv, bw)
                    due += every
                # every suspension and tyre force in one compiled call (fullcar_bullet.kernels.van_step_base),
                # which finds the wheels from the base's state and the joints', and looks the road up under
                # them; the joint states are unpacked here: handing numba the nested tuples cost more
                (q_fl, v_fl, _, _), (q_fr, v_fr, _, _), (q_h, v_h, _, _), (psi, v_psi, _, _), (_, w_fl, _, _), \
                    (_, w_fr, _, _), (_, w_rl, _, _), (_, w_rr, _, _), (d_fl, u_fl, _, _), (d_fr, u_fr, _, _), \
                    (d_r, u_r, _, _) = js
                forces, base_f, base_t = van(packed, grid, work, q_fl, v_fl, q_fr, v_fr, q_h, v_h, psi, v_psi, w_fl,
                                             w_fr, w_rl, w_rr, d_fl, u_fl, d_fr, u_fr, d_r, u_r, bp, bo, bv, bw)
                # positional (pybullet matches keywords by name, 0.3-0.6 us a call); in TORQUE_CONTROL the
                # target and gain sequences are read and ignored, so the forces stand in for them
                set_motors(body, torque_j, TORQUE, forces, forces, forces, forces, forces, cid)
                apply_force(body, -1, base_f, aero_p, WORLD, cid)
                apply_torque(body, -1, base_t, WORLD, cid)
                step(cid)
        self.steps += n
        self.t = self.steps * dt
        if n > 0:
            o = self._out[:OUT_SUM_FY + 1].tolist()
            self.last_Fz, self.last_Fx, self.last_Fy = o[OUT_FZ:OUT_FZ + 4], o[OUT_FX:OUT_FX + 4], o[OUT_FY:OUT_FY + 4]
            self.last_Mz = o[OUT_MZ:OUT_MZ + 4] if c.mz_on else [0.0] * 4
            self.last_travel = o[OUT_TRAVEL:OUT_TRAVEL + 4]
            self.last_clearance = o[OUT_CLEAR:OUT_CLEAR + 4]
            self.last_force = (o[OUT_SUM_FX] + aero_f[0], o[OUT_SUM_FY] + aero_f[1])
            if self.samples is not None and self.steps % self.samples.every == 0:
                self._sample_now()

    def _advance_direct(self, n: int):
        """``n`` steps of :meth:`advance` in one compiled call on pybullet's C API
        (:func:`fullcar_bullet.bullet_api.van_block`: the Python loop's calls, in its order), with the block's
        controls already set; the samples of record_samples written into their rows by the same call."""
        c, s = self._const, self.samples
        s0, _, every, due = self._sampling()
        if s is None:
            rows, row = c.no_rows, 0
        else:
            while s.capacity < s.n + n // every + 1:
                s.grow()
            rows, row = s.rows, s.n
        sm, fn = c.direct
        code, done, row = c.van_block(fn, sm, self.body, pb.TORQUE_CONTROL, pb.WORLD_FRAME, c.index, c.packed, c.grid,
                                      self._work, n, c.scratch, c.addresses, rows, row, every, due, s0, self.dt)
        if s is not None:
            s.n = row
        if code != bullet_api.OK:
            self.steps += done
            self.t = self.steps * self.dt
            raise pb.error("the state query failed" if code == bullet_api.STATE_FAILED else "stepSimulation failed")

    def _sampling(self):
        """(steps so far, the sample writer, steps per sample, the step of the block at which the next
        sample is due: -1 without record_samples) for a block's loop; a block's last sample is taken after it
        (_sample_now)."""
        s0 = self.steps
        if self.samples is None:
            return s0, None, 0, -1
        every = self.samples.every
        return s0, self._sample, every, every - s0 % every

    def _advance_general(self, n: int):
        """``n`` steps of :meth:`advance` on cast rays (``Ground(ray_cast=True)``: the wheels' link states,
        pybullet's ``rayTestBatch`` and :func:`fullcar_bullet.kernels.van_step`) or with the reference step
        (each tyre's force at its contact point and its aligning torque applied by pybullet), with the block's
        controls already set."""
        cid, body, c = self.cid, self.body, self._const
        get_joints, get_links, rays = pb.getJointStates, pb.getLinkStates, pb.rayTestBatch
        get_base, get_velocity = pb.getBasePositionAndOrientation, pb.getBaseVelocity
        set_motors, apply_force, step = pb.setJointMotorControlArray, pb.applyExternalForce, pb.stepSimulation
        apply_torque = pb.applyExternalTorque
        TORQUE, WORLD = pb.TORQUE_CONTROL, pb.WORLD_FRAME
        state_j, torque_j, wheel_l = c.state_j, c.torque_j, c.wheel_l
        van, tp, cfg, leg_f, leg_r, sides = c.van_step, c.tyre_params, c.van, c.leg_f, c.leg_r, c.sides
        mz_on, n_rays, L, packed, grid = c.mz_on, c.n_rays, c.ray_length, c.packed, c.grid
        work, ctl, slip, out = self._work, c.steer, self._slip, self._out
        w = work.tolist()
        drive_t, gv = tuple(w[W_DRIVE:W_DRIVE + 4]), tuple(w[W_GV:W_GV + 4])
        aero_f, aero_p = tuple(w[W_AERO_F:W_AERO_F + 3]), tuple(w[W_AERO_P:W_AERO_P + 3])
        ray_cast, reference = c.ray_cast, c.reference
        s0, take, every, due = self._sampling()
        for j in range(n):
            js = get_joints(body, state_j, cid)
            if j == due:  # record_samples: the state after the step before
                take(s0 + j, js, *get_base(body, cid), *get_velocity(body, cid))
                due += every
            (q_fl, v_fl, _, _), (q_fr, v_fr, _, _), (q_h, v_h, _, _), (psi, v_psi, _, _), \
                (a_fl, w_fl, _, _), (a_fr, w_fr, _, _), (a_rl, w_rl, _, _), (a_rr, w_rr, _, _), \
                (d_fl, u_fl, _, _), (d_fr, u_fr, _, _), (d_r, u_r, _, _) = js
            if ray_cast:  # rays straight down from the wheel centres (spread along the heading if n_rays > 1)
                ls = get_links(body, wheel_l, 1, 1, cid)
                st = (d_fl, u_fl, d_fr, u_fr, d_r, u_r, a_fl, a_fr, a_rl, a_rr)
                (p0, o0, _, _, _, _, v0, r0), (p1, o1, _, _, _, _, v1, r1), (p2, o2, _, _, _, _, v2, r2), \
                    (p3, o3, _, _, _, _, v3, r3) = ls
                if n_rays == 1:
                    frm = [p0, p1, p2, p3]
                    to = [(x, y, z - L) for x, y, z in frm]
                else:
                    frm, to = self._ray_points(ls)
                joint_forces, base_f, base_t, wheels = van(
                    tp, cfg, leg_f, leg_r, q_fl, v_fl, q_fr, v_fr, q_h, v_h, psi, v_psi, w_fl, w_fr, w_rl, w_rr, st,
                    p0, o0, v0, r0, p1, o1, v1, r1, p2, o2, v2, r2, p3, o3, v3, r3, rays(frm, to, physicsClientId=cid),
                    drive_t, gv, sides, ctl, aero_f, aero_p, slip, out)
            else:  # the road looked up (fullcar_bullet.kernels.van_step_base); the tyres' loads are in ``out``
                bp, bo = get_base(body, cid)
                bv, bw = get_velocity(body, cid)
                joint_forces, base_f, base_t = van(packed, grid, work, q_fl, v_fl, q_fr, v_fr, q_h, v_h, psi, v_psi,
                                                   w_fl, w_fr, w_rl, w_rr, d_fl, u_fl, d_fr, u_fr, d_r, u_r, bp, bo, bv,
                                                   bw)
                wheels = [_wheel_out(out, i) for i in range(4)]
            set_motors(body, torque_j, TORQUE, forces=joint_forces, physicsClientId=cid)
            if reference:  # each tyre at its contact point, the drag at the CG
                for link, (force, point, torque, fz) in zip(wheel_l, wheels):
                    if fz > 0.0:
                        apply_force(body, link, force, point, WORLD, physicsClientId=cid)
                        if mz_on:
                            apply_torque(body, link, torque, WORLD, physicsClientId=cid)
                apply_force(body, -1, aero_f, aero_p, WORLD, physicsClientId=cid)
            else:  # everything else is in the joint forces
                apply_force(body, -1, base_f, aero_p, WORLD, physicsClientId=cid)
                apply_torque(body, -1, base_t, WORLD, physicsClientId=cid)
            step(physicsClientId=cid)

    def steering_torques(self) -> tuple[float, float]:
        """The actuator torques [N m] the steering applied to the front wheels FL, FR in the last step: the
        servos' (:func:`fullcar_bullet.kernels.joint_loads`), or Bullet's velocity motors' with
        ``reference_step``."""
        if self.reference_step:
            js = pb.getJointStates(self.body, self.steer_j, physicsClientId=self.cid)
            return js[0][3], js[1][3]
        return float(self._out[OUT_SERVO]), float(self._out[OUT_SERVO + 1])

    def _ray_points(self, ls):
        """Ray start and end points [m] of ``rays_per_wheel`` > 1 rays per wheel, spread along each wheel's
        horizontal heading over the static contact patch; ``ls`` are the wheels' ``getLinkStates``."""
        frm, to = [], []
        offsets, L, sqrt = self.ray_offsets, self.ray_length, math.sqrt
        for (px, py, pz), (qx, qy, qz, qw), *_ in ls:
            ax_, ay_ = 2.0 * (qx * qy - qw * qz), 1.0 - 2.0 * (qx * qx + qz * qz)
            h = sqrt(ax_ * ax_ + ay_ * ay_)
            hx, hy = ay_ / h, -ax_ / h  # horizontal heading = spin axis x z_world
            for o in offsets:
                frm.append((px + o * hx, py + o * hy, pz))
                to.append((px + o * hx, py + o * hy, pz - L))
        return frm, to

    # ------------------------------------------------------------------------------------------------
    # Plausibility guard: a run that blows up without going non-finite (an absurd characteristic, a step
    # too large for it) shows as energy from nowhere. The body's kinetic and potential energy may not
    # exceed the start's plus all the driveline could have delivered (max_wheel_power x t) plus a margin
    # for road undulation and the suspension's stored energy; the body may not fly off the road or pitch
    # over. Rollover is a verdict of the manoeuvres, not a failure, and is not checked here.
    ENERGY_MARGIN = 0.10  # of the start's kinetic energy, plus ENERGY_FLOOR
    ENERGY_FLOOR = 5000.0  # J
    MAX_RISE = 1.0  # m of body CG above its start
    MAX_PITCH = math.radians(45.0)  # rad

    def _energy(self, vel, rates, z):
        """The body's kinetic and potential energy [J] from the CG velocity ``vel`` (x, y, z) [m/s], the body
        rates ``rates`` (roll, pitch about the body axes, yaw) [rad/s] and the CG height ``z`` [m] (floats or
        arrays)."""
        (i_roll, i_pitch, i_yaw), m = self._inertias, self.total_mass
        kinetic = 0.5 * m * (vel[0] ** 2 + vel[1] ** 2 + vel[2] ** 2) + 0.5 * (
            i_roll * rates[0] ** 2 + i_pitch * rates[1] ** 2 + i_yaw * rates[2] ** 2)
        return kinetic + m * GRAVITY * (z - self.start_z)

    def _energy_budget(self, t):
        """The energy [J] the body may have at time ``t`` [s] (float or array): see the guard above."""
        return (self.start_energy * (1.0 + self.ENERGY_MARGIN) + self.ENERGY_FLOOR
                + self.vehicle.driveline.max_wheel_power * t)

    def _check_plausible(self, t, pos, vel, rates, pitch) -> None:
        energy, budget = self._energy(vel, rates, pos[2]), self._energy_budget(t)
        why = None
        if energy > budget:
            why = (f"the body's energy {energy / 1e3:.1f} kJ exceeds the start's plus all the driveline could "
                   f"deliver ({budget / 1e3:.1f} kJ): energy from nowhere, a numerical blow-up (speed "
                   f"{math.hypot(vel[0], vel[1]):.1f} m/s)")
        elif pos[2] - self.start_z > self.MAX_RISE:
            why = f"the body rose {pos[2] - self.start_z:.2f} m above its start: the van left the road"
        elif abs(pitch) > self.MAX_PITCH:
            why = f"the body pitched {math.degrees(pitch):.0f} deg"
        if why is not None:
            raise SimulationError(f"the full car run is implausible at t = {t:.3f} s: {why}; check the "
                                  "suspension set's scale factors and the time step")

    def _checked_state(self, t, pos, orn, vel, omg):
        """(roll, pitch, yaw [rad], roll rate, pitch rate about the body axes [rad/s]) of the base state at
        time ``t`` [s] (position ``pos`` [m], quaternion ``orn``, velocity ``vel`` [m/s], angular velocity
        ``omg`` [rad/s]); SimulationError if it is not finite or not plausible (the guard above)."""
        # one test for all thirteen: a non-finite component makes the sum non-finite
        if not math.isfinite(sum(pos) + sum(orn) + sum(vel) + sum(omg)):
            raise SimulationError(f"the full car diverged at t = {t:.3f} s (non-finite body state)")
        roll, pitch, yaw = euler_from_quaternion(orn)
        p, q, _ = _rotate_inverse(orn, omg)
        self._check_plausible(t, pos, vel, (p, q, omg[2]), pitch)
        return roll, pitch, yaw, p, q

    def _state(self):
        """(position [m], quaternion, velocity [m/s], angular velocity [rad/s] of the base, the joint states of
        ``state_j`` (position and rate first in each), the wheels' poses (x, y, z [m], qx, qy, qz, qw) FL, FR,
        RL, RR) now: one state query through pybullet's C API (fullcar_bullet.bullet_api.read_state), else
        pybullet's three queries. The wheels' frames follow from the base and the joints, as the in-loop samples
        get them (kernels.wheel_frames): exact where getLinkStates' come rounded to float32."""
        c = self._const
        if c.direct is not None:
            v = self._read_direct()
            w = bullet_api.S_WHEELS
            return (tuple(v[0:3]), tuple(v[3:7]), tuple(v[7:10]), tuple(v[10:13]), tuple(zip(v[13:24], v[24:35])),
                    (tuple(v[w:w + 7]), tuple(v[w + 7:w + 14]), tuple(v[w + 14:w + 21]), tuple(v[w + 21:w + 28])))
        cid, body = self.cid, self.body
        pos, orn = pb.getBasePositionAndOrientation(body, cid)
        vel, omg = pb.getBaseVelocity(body, cid)
        js = pb.getJointStates(body, c.state_j, cid)
        return pos, orn, vel, omg, js, c.wheel_poses(c.kinematics, pos, orn, js)

    def _read_direct(self) -> list:
        """The state array of one state query through pybullet's C API (``bullet_api.S_*``) as a list."""
        c = self._const
        sm, fn = c.direct
        if c.read_state(fn, sm, self.body, c.index, c.kinematics, c.addresses, c.state) != bullet_api.OK:
            raise pb.error("the state query failed")
        return c.state.tolist()

    def _steering_state(self, js) -> tuple:
        """(FL, FR and rear steer angles [rad], rear axle roll [rad] and roll rate [rad/s]) of the joint states
        ``js`` (``state_j``'s order): what the next block's steering ramp starts from."""
        return js[8][0], js[9][0], js[10][0], js[3][0], js[3][1]

    def measure(self) -> Measurement:
        """The state after the last step (one state query on pybullet's C API, else three pybullet queries;
        call it at the sample rate)."""
        c = self._const
        if c.direct is not None:  # the C API's state array read as it is, no joint-state tuples built
            v = self._read_direct()
            pos, orn, vel, omg = tuple(v[0:3]), tuple(v[3:7]), tuple(v[7:10]), tuple(v[10:13])
            w, jq, ju = bullet_api.S_WHEELS, bullet_api.S_Q, bullet_api.S_U
            wheel_poses = (tuple(v[w:w + 7]), tuple(v[w + 7:w + 14]), tuple(v[w + 14:w + 21]),
                           tuple(v[w + 21:w + 28]))
            js, steering = None, (v[jq + 8], v[jq + 9], v[jq + 10], v[jq + 3], v[ju + 3])
        else:
            pos, orn, vel, omg, js, wheel_poses = self._state()
            steering = self._steering_state(js)
        roll, pitch, yaw, p, q = self._checked_state(self.t, pos, orn, vel, omg)
        r = omg[2]  # yaw velocity about the vertical (ISO 8855 intermediate axes); p, q about the body axes
        # what set_controls and the next advance read at this step (the same state: no extra queries)
        self._measured = (self.steps, pos, orn, vel, omg, js, steering)
        fx, fy = self.last_force
        cy, sy = math.cos(yaw), math.sin(yaw)
        m = self.total_mass
        f0, f1, f2, f3 = fz = tuple(self.last_Fz)
        return Measurement(
            t=self.t, position=pos, orientation=orn, roll=roll, pitch=pitch, yaw=yaw,
            roll_rate=p, pitch_rate=q, yaw_rate=r, velocity=vel, speed=math.hypot(vel[0], vel[1]),
            ax=(fx * cy + fy * sy) / m, ay=(-fx * sy + fy * cy) / m, steer=steering[:2],
            Fz=fz, Fx=tuple(self.last_Fx), Fy=tuple(self.last_Fy), travel=tuple(self.last_travel),
            wheel_lift=(0.0 if f0 > 0.0 else 1.0, 0.0 if f1 > 0.0 else 1.0, 0.0 if f2 > 0.0 else 1.0,
                        0.0 if f3 > 0.0 else 1.0),
            clearance=tuple(self.last_clearance), wheel_poses=wheel_poses,
            rear_steer=steering[2])

    # ------------------------------------------------------------------------------------------------
    # Samples inside the step loop (a ride records 500 per second): the same state as measure() at the same
    # instants, from the joint and base states the loop queries and the compiled step's outputs, written to
    # a numpy row; the derived quantities and the wheels' frames are computed per block.
    def record_samples(self, every: int) -> Samples:
        """From now on sample the state every ``every`` physics steps inside :meth:`advance` (a block's
        steps should be a multiple of it, so that each block ends with a sample); the present state is the
        first sample. Every sample passes measure()'s guard when taken (:meth:`take_samples`); one at a
        block's end (what a driver reads) must be finite at once. Returns the :class:`Samples` buffer.

        ``every``: physics steps per sample (>= 1).
        """
        if not (isinstance(every, int) and every >= 1):
            raise ValueError(f"every must be a number of steps >= 1, got {every!r}")
        self.samples = Samples(every)
        self._out_bytes = memoryview(self._out[:ROW_SIZE - ROW_OUT]).cast("B")  # what a row copies of the outputs
        self._sample_now()
        return self.samples

    def _sample(self, steps, js, pos, orn, vel, omg):
        """Write the sample of the state after step ``steps``: the step loop's joint states ``js``
        (``state_j``), the base's position ``pos`` [m], quaternion ``orn``, velocity ``vel`` [m/s] and angular
        velocity ``omg`` [rad/s], and the outputs of the step before (the wheels' frames follow from the base
        and the joints when the samples are taken)."""
        self._sample_q(steps, [j[0] for j in js], pos, orn, vel, omg)

    def _sample_q(self, steps, q, pos, orn, vel, omg):
        """:meth:`_sample` with the eleven joint positions ``q`` [m, rad] (``state_j``'s order) in place of the
        joint states."""
        a, s = self.aero_force, self.samples
        n = s.n
        if n == s.capacity:
            s.grow()
        at = n * ROW_BYTES
        s._pack(s.bytes, at, steps * self.dt, *pos, *orn, *vel, *omg, *q, a[0], a[1])
        s.bytes[at + OUT_AT:at + ROW_BYTES] = self._out_bytes
        s.n = n + 1

    def _sample_now(self) -> None:
        """Sample the present state (the start, or a block's end) and check that it is finite; keep its queries as
        measure() does, for set_controls and the next block's first step."""
        if self._const.direct is not None:  # the C API's state array as it is
            v = self._read_direct()
            pos, orn, vel, omg = tuple(v[0:3]), tuple(v[3:7]), tuple(v[7:10]), tuple(v[10:13])
            jq, ju = bullet_api.S_Q, bullet_api.S_U
            self._sample_q(self.steps, v[jq:jq + 11], pos, orn, vel, omg)
            js, steering = None, (v[jq + 8], v[jq + 9], v[jq + 10], v[jq + 3], v[ju + 3])
        else:
            pos, orn, vel, omg, js, _ = self._state()
            self._sample(self.steps, js, pos, orn, vel, omg)
            steering = self._steering_state(js)
        # what the driver reads is finite; the guard itself runs on every sample when they are taken
        if not math.isfinite(sum(pos) + sum(orn) + sum(vel) + sum(omg)):
            raise SimulationError(f"the full car diverged at t = {self.t:.3f} s (non-finite body state)")
        self._measured = (self.steps, pos, orn, vel, omg, js, steering)
        self.samples.latest = (self.t, pos, orn, vel)

    def take_samples(self) -> tuple[dict, SimulationError | None]:
        """The samples written since the last call, as arrays, and the buffer emptied; every sample passes
        measure()'s guard. Returns (columns, error): the columns are :class:`Measurement`'s fields, each an
        array with one row per sample (t (n,), position (n, 3), ..., wheel_poses (n, 4, 7)), up to the first
        sample that fails the guard; error is that failure's :class:`SimulationError`, else None."""
        s = self.samples
        r = s.rows[:s.n].copy()
        s.n = 0
        t, pos, vel, omg = r[:, ROW_T], r[:, ROW_POS:ROW_POS + 3], r[:, ROW_VEL:ROW_VEL + 3], r[:, ROW_OMG:ROW_OMG + 3]
        x, y, z, w = r[:, ROW_ORN:ROW_ORN + 4].T
        # euler_from_quaternion and _rotate_inverse on the arrays
        roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
        pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
        yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        wx, wy, wz = omg.T
        p = (1 - 2 * (y * y + z * z)) * wx + 2 * (x * y + w * z) * wy + 2 * (x * z - w * y) * wz
        q = 2 * (x * y - w * z) * wx + (1 - 2 * (x * x + z * z)) * wy + 2 * (y * z + w * x) * wz
        v = vel.T
        bad = ~np.isfinite(r[:, ROW_POS:ROW_JOINTS]).all(axis=1) | (pos[:, 2] - self.start_z > self.MAX_RISE)
        bad |= (self._energy(v, (p, q, wz), pos[:, 2]) > self._energy_budget(t)) | (np.abs(pitch) > self.MAX_PITCH)
        n, error = len(t), None
        for i in np.flatnonzero(bad):  # the guard's own verdict and message on the first failing sample
            try:
                self._checked_state(float(t[i]), tuple(pos[i]), tuple(r[i, ROW_ORN:ROW_ORN + 4]), tuple(vel[i]),
                                    tuple(omg[i]))
            except SimulationError as e:
                n, error = int(i), e
                break
        fx, fy = r[:, ROW_OUT + OUT_SUM_FX] + r[:, ROW_AERO], r[:, ROW_OUT + OUT_SUM_FY] + r[:, ROW_AERO + 1]
        cy, sy, m = np.cos(yaw), np.sin(yaw), self.total_mass
        o, j = ROW_OUT, ROW_JOINTS
        fz = r[:, o + OUT_FZ:o + OUT_FZ + 4]
        wheels = np.empty((len(t), 4, 7))
        wheel_frames(self._const.kinematics, r[:, ROW_POS:ROW_VEL], np.ascontiguousarray(r[:, j:j + 11]), wheels)
        cols = dict(t=t, position=pos, orientation=r[:, ROW_ORN:ROW_ORN + 4], roll=roll, pitch=pitch, yaw=yaw,
                    roll_rate=p, pitch_rate=q, yaw_rate=wz, velocity=vel, speed=np.hypot(v[0], v[1]),
                    ax=(fx * cy + fy * sy) / m, ay=(-fx * sy + fy * cy) / m, steer=r[:, j + 8:j + 10],
                    Fz=fz, Fx=r[:, o + OUT_FX:o + OUT_FX + 4], Fy=r[:, o + OUT_FY:o + OUT_FY + 4],
                    travel=r[:, o + OUT_TRAVEL:o + OUT_TRAVEL + 4], wheel_lift=np.where(fz > 0.0, 0.0, 1.0),
                    clearance=r[:, o + OUT_CLEAR:o + OUT_CLEAR + 4], wheel_poses=wheels, rear_steer=r[:, j + 10])
        if n < len(t):
            cols = {k: a[:n] for k, a in cols.items()}
        return cols, error
