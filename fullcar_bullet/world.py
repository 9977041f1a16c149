"""The pybullet side of the model: physics client, ground (plane or heightfield), loading and checking a URDF.

Every setting here follows the measured engine notes (shared/notes/engine-notes.md, sections 2 and 7):
``URDF_USE_INERTIA_FROM_FILE`` (otherwise Bullet recomputes inertias from collision shapes and links
without shapes get ~1e-5 kg m^2), the default velocity motors switched off (they act as joint friction),
Bullet's default link damping set to zero, the spin joints' default 100 rad/s speed cap raised, and the
heightfield laid out with rows along x, data index j*rows + i, and the body offset for Bullet's AABB
centring in x, y and z.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import numpy as np

from fullcar_bullet._bullet import pb
from fullcar_bullet.model import Link
from lumped.errors import DataFileError, SuspoptError

# The wheels' spin-speed cap [rad/s]: pybullet's default of 100 rad/s is 117 km/h on this tyre.
MAX_SPIN_SPEED = 400.0


class ModelError(SuspoptError, ValueError):
    """The loaded multibody model does not match what the simulation expects (e.g. a missing joint)."""


# Released clients kept for the next connect(): a new DIRECT client costs about 15 ms (a DLC run's set-up is
# a tenth of its step loop), resetSimulation about 2 ms, and it rebuilds the dynamics world from nothing, so a
# reused client starts from the same state as a new one. At most POOL_SIZE are kept; the lock guards the list
# (a warm-up thread may create a van beside the main thread).
POOL_SIZE = 2
_pool: list[int] = []
_pool_lock = threading.Lock()


def connect(dt: float) -> int:
    """A headless (DIRECT) physics client with an empty world, gravity and a fixed step ``dt`` [s]: a
    released one (:func:`disconnect`) if there is one, else a new one."""
    from lumped.vehicle.description import GRAVITY

    with _pool_lock:
        cid = _pool.pop() if _pool else None
    if cid is None or not pb.isConnected(physicsClientId=cid):
        cid = pb.connect(pb.DIRECT)
        pb.resetSimulation(physicsClientId=cid)
    # else: the world was reset when the client was released (disconnect), nothing has used it since
    pb.setGravity(0.0, 0.0, -GRAVITY, physicsClientId=cid)
    pb.setPhysicsEngineParameter(fixedTimeStep=dt, numSubSteps=0, deterministicOverlappingPairs=1,
                                 physicsClientId=cid)
    return cid


def disconnect(cid: int) -> None:
    """Release pybullet client ``cid``: its world is emptied and the client kept for the next
    :func:`connect` (up to POOL_SIZE of them), else disconnected; an already released or closed client is no
    error.

    ``cid``: the pybullet client id.
    """
    try:
        pb.resetSimulation(physicsClientId=cid)  # free the world now; connect() hands it out as it is
    except pb.error:
        return
    with _pool_lock:
        if cid in _pool:
            return
        if len(_pool) < POOL_SIZE:
            _pool.append(cid)
            return
    try:
        pb.disconnect(physicsClientId=cid)
    except pb.error:
        pass


def close_pool() -> None:
    """Disconnect the released clients :func:`disconnect` keeps (the next :func:`connect` makes a new one)."""
    with _pool_lock:
        idle = list(_pool)
        _pool.clear()
    for cid in idle:
        try:
            pb.disconnect(physicsClientId=cid)
        except pb.error:
            pass


def add_plane(cid: int) -> int:
    """A flat ground plane at z = 0 (the rays hit it; there is no other contact).

    ``cid``: the pybullet client id.
    """
    shape = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=cid)
    return pb.createMultiBody(0, shape, physicsClientId=cid)


@dataclass(frozen=True, eq=False)
class HeightfieldSpec:
    """A heightfield grid: ``x0`` [m] world x of the first row of points, spacings ``dx``, ``dy`` [m],
    heights ``h`` [m] of shape (nx, ny) with h[i, j] at (x0 + i dx, y0 + j dy)."""

    x0: float
    y0: float
    dx: float
    dy: float
    h: np.ndarray

    @property
    def x1(self) -> float:
        """World x of the last row [m]."""
        return self.x0 + (self.h.shape[0] - 1) * self.dx

    def height(self, x, y):
        """Bilinear interpolation of the grid [m] (a check of what Bullet triangulates).

        ``x``, ``y``: world coordinates [m] (arrays broadcast), clipped to the grid.
        """
        fi = (np.asarray(x) - self.x0) / self.dx
        fj = (np.asarray(y) - self.y0) / self.dy
        i = np.clip(np.floor(fi).astype(int), 0, self.h.shape[0] - 2)
        j = np.clip(np.floor(fj).astype(int), 0, self.h.shape[1] - 2)
        u, w = fi - i, fj - j
        h = self.h
        return ((1 - u) * (1 - w) * h[i, j] + u * (1 - w) * h[i + 1, j] + (1 - u) * w * h[i, j + 1]
                + u * w * h[i + 1, j + 1])


def road_heightfield(road, x_start: float, x_end: float, y_min: float, y_max: float, track: float,
                     dx: float = 0.05, dy: float = 0.25, s0: float | None = None) -> HeightfieldSpec:
    """Sample a road of :mod:`lumped.excitation` onto a grid from x_start to x_end, y_min to y_max [m].

    The road's distance coordinate is world x - ``s0`` [m] (default ``x_start``); its left track lies at
    y = +track/2 and its right track at y = -track/2 [m]. Across the road the height is interpolated
    linearly between the two tracks and constant outside them, so one road definition gives both wheel
    tracks of the lumped models and the full car. Outside [0, road.length] the road module gives zero
    height (flat run-in and run-out).

    Across the road the grid has a point on each track: its spacing is the largest track / n not above
    ``dy``, and it reaches at least from ``y_min`` to ``y_max``. Bullet interpolates linearly between grid
    points, so a track between two points would carry a mix of its own height and the other track's (a
    track 0.04 m inside a 0.25 m cell lost 4.4 % of an antisymmetric input).

    ``road``: a road of :mod:`lumped.excitation`; ``dx``: grid spacing along the road [m]; ``dy``: largest grid
    spacing across the road [m]; ``x_start``, ``x_end``: the grid's extent in world x [m]; ``y_min``,
    ``y_max``: the least extent across the road [m]; ``track``: the track width that separates the two road
    tracks [m]; ``s0``: world x of the road's start [m].
    """
    nx = int(round((x_end - x_start) / dx)) + 1
    half = 0.5 * track
    dy = track / math.ceil(track / dy - 1e-9)
    lo = -half - dy * math.ceil((-half - y_min) / dy - 1e-9)
    ny = int(round((half + dy * math.ceil((y_max - half) / dy - 1e-9) - lo) / dy)) + 1
    xs = x_start + np.arange(nx) * dx
    ys = lo + np.arange(ny) * dy
    s = xs - (x_start if s0 is None else s0)
    left = np.asarray(road.height(s, "left"), dtype=float)
    right = np.asarray(road.height(s, "right"), dtype=float)
    w = np.clip((ys + 0.5 * track) / track, 0.0, 1.0)  # 0 on the right track, 1 on the left
    h = right[:, None] + (left - right)[:, None] * w[None, :]
    return HeightfieldSpec(x0=float(x_start), y0=float(lo), dx=float(dx), dy=float(dy), h=h)


def add_flat_slab(cid: int, x0: float, x1: float, half_width: float = 60.0) -> int:
    """A flat slab whose top is the plane z = 0 between x0 and x1 [m] (|y| <= half_width [m]): the flat road
    before and after a heightfield, which must not overlap it (a plane would hide the heightfield's dips).

    ``cid``: the pybullet client id.
    """
    thick = 0.5
    shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[0.5 * (x1 - x0), half_width, thick],
                                    physicsClientId=cid)
    return pb.createMultiBody(0, shape, basePosition=[0.5 * (x0 + x1), 0.0, -thick], physicsClientId=cid)


def add_heightfield(cid: int, spec: HeightfieldSpec) -> int:
    """Create the heightfield body (engine-notes 2.6 and pitfall 8).

    ``cid``: the pybullet client id; ``spec``: the sampled grid (:func:`road_heightfield`).
    """
    nx, ny = spec.h.shape
    data = spec.h.T.ravel().tolist()  # Bullet reads data[j * rows + i] with i along x
    shape = pb.createCollisionShape(pb.GEOM_HEIGHTFIELD, meshScale=[spec.dx, spec.dy, 1.0],
                                    heightfieldTextureScaling=1, heightfieldData=data, numHeightfieldRows=nx,
                                    numHeightfieldColumns=ny, physicsClientId=cid)
    cx = spec.x0 + 0.5 * (nx - 1) * spec.dx
    cy = spec.y0 + 0.5 * (ny - 1) * spec.dy
    cz = 0.5 * (float(spec.h.max()) + float(spec.h.min()))  # Bullet centres the shape on its AABB
    return pb.createMultiBody(0, shape, basePosition=[cx, cy, cz], physicsClientId=cid)


@dataclass(frozen=True)
class LoadedModel:
    """A loaded URDF: body id and the joint index of every joint name (link index == joint index)."""

    body: int
    joints: dict[str, int]

    def index(self, name: str) -> int:
        """The pybullet joint index of joint ``name``; an unknown name is a :class:`ModelError` listing the
        joints.

        ``name``: the joint's name in the URDF.
        """
        try:
            return self.joints[name]
        except KeyError:
            raise ModelError(f"the URDF has no joint named {name!r} (joints: {', '.join(self.joints)})") from None


def load_model(cid: int, urdf: str, links: list[Link], base_position, base_orientation=(0.0, 0.0, 0.0, 1.0),
               fixed_base: bool = False, spin_joints: tuple[str, ...] = ()) -> LoadedModel:
    """Load ``urdf``, look every expected joint up by name, and check that pybullet's masses, inertias and
    joint frames agree with ``links`` (the model the vehicle description gives); then switch off the
    default motors and damping (engine notes, pitfalls 1, 3, 4 and 5).

    ``cid``: the pybullet client id; ``links``: the expected links; ``base_position``: initial base position (x,
    y, z) [m]; ``base_orientation``: initial base orientation quaternion (x, y, z, w); ``fixed_base``: fix the
    base to the world (the rigs); ``spin_joints``: wheel spin joints whose speed limit is raised to
    MAX_SPIN_SPEED.
    """
    try:
        body = pb.loadURDF(str(urdf), list(base_position), list(base_orientation), useFixedBase=fixed_base,
                           flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=cid)
    except pb.error as e:
        raise DataFileError(f"{urdf}: pybullet could not load the URDF ({e})") from None
    n = pb.getNumJoints(body, physicsClientId=cid)
    joints = {}
    for j in range(n):
        info = pb.getJointInfo(body, j, physicsClientId=cid)
        joints[info[1].decode()] = j
    model = LoadedModel(body, joints)
    for link in links:
        if link.joint is not None:
            model.index(link.joint)
    check_loaded(cid, model, links, urdf)
    pb.setJointMotorControlArray(body, list(range(n)), pb.VELOCITY_CONTROL, forces=[0.0] * n, physicsClientId=cid)
    for li in range(-1, n):
        pb.changeDynamics(body, li, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0, physicsClientId=cid)
    for name in spin_joints:
        pb.changeDynamics(body, model.index(name), maxJointVelocity=MAX_SPIN_SPEED, physicsClientId=cid)
    return model


def loaded_links(cid: int, model: LoadedModel) -> dict[str, tuple[float, tuple, tuple]]:
    """What pybullet holds for each link: name -> (mass [kg], local inertia diagonal [kg m^2], local
    inertial position [m]); the base is under its link name.

    ``cid``: the pybullet client id; ``model``: the loaded model.
    """
    body = model.body
    out = {}
    base_name = pb.getBodyInfo(body, physicsClientId=cid)[0].decode()
    d = pb.getDynamicsInfo(body, -1, physicsClientId=cid)
    out[base_name] = (d[0], tuple(d[2]), tuple(d[3]))
    for _, j in model.joints.items():
        info = pb.getJointInfo(body, j, physicsClientId=cid)
        d = pb.getDynamicsInfo(body, j, physicsClientId=cid)
        out[info[12].decode()] = (d[0], tuple(d[2]), tuple(d[3]))
    return out


def check_loaded(cid: int, model: LoadedModel, links: list[Link], where: str) -> None:
    """Compare pybullet's view of the loaded model with the expected links; raise :class:`ModelError`
    naming the first differences. Joint frames are compared as pybullet reports them: relative to the
    parent's centre of mass.

    ``cid``: the pybullet client id; ``model``: the loaded model; ``links``: the expected links; ``where``: the
    model's file, for the error message.
    """
    held = loaded_links(cid, model)
    by_name = {lk.name: lk for lk in links}
    problems = []
    tol = 1e-6
    for name, lk in by_name.items():
        if name not in held:
            problems.append(f"link {name!r} not loaded")
            continue
        mass, inertia, com = held[name]
        if lk.mass > 0.0 and not math.isclose(mass, lk.mass, rel_tol=tol):
            problems.append(f"link {name!r}: pybullet mass {mass} kg, expected {lk.mass} kg")
        if lk.mass > 0.0 and not all(math.isclose(a, b, rel_tol=tol, abs_tol=1e-9)
                                     for a, b in zip(inertia, lk.inertia)):
            problems.append(f"link {name!r}: pybullet inertia {inertia}, expected {lk.inertia} "
                            "(loaded without URDF_USE_INERTIA_FROM_FILE?)")
        if not all(abs(a - b) < 1e-9 for a, b in zip(com, lk.com)):
            problems.append(f"link {name!r}: pybullet inertial position {com}, expected {lk.com}")
    for lk in links:
        if lk.joint is None:
            continue
        info = pb.getJointInfo(model.body, model.index(lk.joint), physicsClientId=cid)
        parent_com = by_name[lk.parent].com
        expected = tuple(o - c for o, c in zip(lk.origin, parent_com))
        if not all(abs(a - b) < 1e-9 for a, b in zip(info[14], expected)):
            problems.append(f"joint {lk.joint!r}: pybullet frame {info[14]}, expected {expected}")
        axis = info[13]
        if not all(abs(a - b) < 1e-9 for a, b in zip(axis, lk.axis)):
            problems.append(f"joint {lk.joint!r}: pybullet axis {axis}, expected {lk.axis}")
    if problems:
        raise ModelError(f"{where}: the loaded model disagrees with the vehicle description: "
                         + "; ".join(problems[:6]))
