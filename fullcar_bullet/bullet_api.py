"""The fast step's block of physics steps compiled whole, calling pybullet's own C API (``b3...``) directly.

Through pybullet's Python functions a step costs six calls besides ``stepSimulation``, and most of their cost
is not Bullet's: each query copies the whole body state (about 30 kB) from the server, and
``getJointStates`` builds twelve Python objects and copies a 2.3 kB joint record per joint; the base's
position and velocity need two more such queries; the motor and force calls parse their arguments and copy
the joint records again (``examples/pybullet/pybullet.c``, ``PhysicsClientC_API.cpp``). The C API that
pybullet's extension is built on, and exports, gives the same results with one state query a step (the
base's pose and velocities and every joint's position and rate come with it), the joint torques set by their
velocity indices, and no Python object at all: :func:`van_block`
runs a whole control block of :func:`fullcar_bullet.kernels.van_step_base` steps in one compiled call, with
the same commands in the same order as the Python loop, so the run is bit-identical to it
(``tests/test_fullcar_step.py``).

The one thing the C API needs that pybullet does not export is the client handle behind a
``physicsClientId``: pybullet keeps it in its static array ``sPhysicsClients1``, whose address comes from the
extension's ELF symbol table (pybullet's wheels are built with it). :func:`direct_client` finds it and checks
the handle against pybullet's own answers (joint count, a whole state query compared value by value) before
anything uses it; where any of this fails (a stripped or non-ELF build, another layout) it returns None and
the step runs through pybullet's Python functions, as before, and so it does with ``SUSPOPT_BULLET_C_API=0``
in the environment.
"""

from __future__ import annotations

import ctypes
import os
import struct
import sys
from functools import lru_cache

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from fullcar_bullet._bullet import pb
from fullcar_bullet.kernels import OUT_SIZE, W_AERO_F, W_OUT, four_wheel_poses, van_step_base

# pybullet's status codes (examples/SharedMemory/SharedMemoryPublic.h, EnumSharedMemoryServerStatus); the
# first is checked against the running build by direct_client
STATE_COMPLETED = 21  # CMD_ACTUAL_STATE_UPDATE_COMPLETED
STEP_COMPLETED = 26  # CMD_STEP_FORWARD_SIMULATION_COMPLETED
# the environment variable that turns the C API off (``SUSPOPT_BULLET_C_API=0``: every step through
# pybullet's Python functions, bit-identical and slower), for a build where the handle checks but misbehaves
SWITCH = "SUSPOPT_BULLET_C_API"
MAX_PHYSICS_CLIENTS = 1024  # pybullet.c's size of sPhysicsClients1
# the C functions van_block calls, by their index in its function-address array
_FUNCTIONS = ("b3RequestActualStateCommandInit", "b3SubmitClientCommandAndWaitStatus", "b3GetStatusType",
              "b3GetStatusActualState", "b3JointControlCommandInit2", "b3JointControlSetDesiredForceTorque",
              "b3ApplyExternalForceCommandInit", "b3ApplyExternalForce", "b3ApplyExternalTorque",
              "b3InitStepSimulationCommand")
(F_STATE_INIT, F_SUBMIT, F_STATUS_TYPE, F_ACTUAL_STATE, F_JOINT_INIT, F_SET_TORQUE, F_FORCE_INIT, F_FORCE,
 F_TORQUE, F_STEP_INIT) = range(len(_FUNCTIONS))
# a sample row's values before the step's outputs (sim.ROW_OUT)
SAMPLE_HEAD = 27
# van_block's result codes
OK, STATE_FAILED, STEP_FAILED = 0, 1, 2


def _elf_symbols(path: str, names) -> dict:
    """The values (addresses relative to the load base) of the named symbols in the ELF file ``path``'s
    symbol table (``.symtab``; names absent or a file that is not a 64-bit little-endian ELF: {}), read
    without loading the rest of the file. ``names``: the symbol names."""
    with open(path, "rb") as f:
        head = f.read(64)
        if head[:6] != b"\x7fELF\x02\x01":
            return {}
        shoff, = struct.unpack_from("<Q", head, 0x28)
        shentsize, shnum = struct.unpack_from("<HH", head, 0x3A)
        f.seek(shoff)
        table = f.read(shentsize * shnum)
        sections = [struct.unpack_from("<IIQQQQIIQQ", table, i * shentsize) for i in range(shnum)]
        symtab = next((s for s in sections if s[1] == 2), None)  # SHT_SYMTAB
        if symtab is None:
            return {}
        strtab = sections[symtab[6]]
        f.seek(strtab[4])
        strings = f.read(strtab[5])
        f.seek(symtab[4])
        raw = f.read(symtab[5])
    sym = np.dtype([("name", "<u4"), ("info", "u1"), ("other", "u1"), ("shndx", "<u2"), ("value", "<u8"),
                    ("size", "<u8")])
    syms = np.frombuffer(raw, sym, count=len(raw) // sym.itemsize)
    found = {}
    for name in names:
        at = strings.find(b"\0" + name.encode() + b"\0")
        hit = syms["value"][syms["name"] == at + 1] if at >= 0 else ()
        if len(hit):
            found[name] = int(hit[0])
    return found


@lru_cache(maxsize=1)
def _library():
    """(ctypes library of pybullet's extension, its function addresses, the address of sPhysicsClients1),
    or None where they cannot be found."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        lib = ctypes.CDLL(pb.__file__)
        syms = _elf_symbols(pb.__file__, ("sPhysicsClients1", "b3CanSubmitCommand"))
        if len(syms) != 2:
            return None
        base = ctypes.cast(lib.b3CanSubmitCommand, ctypes.c_void_p).value - syms["b3CanSubmitCommand"]
        addresses = np.array([ctypes.cast(getattr(lib, f), ctypes.c_void_p).value for f in _FUNCTIONS],
                             dtype=np.int64)
    except (OSError, AttributeError, ValueError):
        return None
    vp, i = ctypes.c_void_p, ctypes.c_int
    for name, res, args in (("b3CanSubmitCommand", i, [vp]), ("b3GetNumJoints", i, [vp, i]),
                            ("b3RequestActualStateCommandInit", vp, [vp, i]),
                            ("b3SubmitClientCommandAndWaitStatus", vp, [vp, vp]), ("b3GetStatusType", i, [vp]),
                            ("b3GetStatusActualState", i, [vp] * 8)):
        fn = getattr(lib, name)
        fn.restype, fn.argtypes = res, args
    return lib, addresses, base + syms["sPhysicsClients1"]


def direct_client(cid: int, body: int, joints) -> tuple[int, np.ndarray] | None:
    """(the C client handle, the C API's function addresses) of pybullet client ``cid``, checked on ``body``
    (its joint count, and one state query through the handle equal to pybullet's
    ``getBasePositionAndOrientation``, ``getBaseVelocity`` and ``getJointStates`` of ``joints``, bit for bit);
    None where the handle cannot be found or does not check (the step then runs through pybullet's Python
    functions). ``cid``: the pybullet client id; ``body``: the body's unique id; ``joints``: joint indices."""
    if os.environ.get(SWITCH, "1").strip() == "0":  # the user asked for pybullet's Python functions
        return None
    found = _library()
    if found is None or not 0 <= cid < MAX_PHYSICS_CLIENTS:
        return None
    lib, addresses, clients = found
    handle = ctypes.c_void_p.from_address(clients + 8 * cid).value
    if not handle or lib.b3CanSubmitCommand(handle) != 1:
        return None
    if lib.b3GetNumJoints(handle, body) != pb.getNumJoints(body, physicsClientId=cid):
        return None
    status = lib.b3SubmitClientCommandAndWaitStatus(handle, lib.b3RequestActualStateCommandInit(handle, body))
    if lib.b3GetStatusType(status) != STATE_COMPLETED:
        return None
    q, u = ctypes.POINTER(ctypes.c_double)(), ctypes.POINTER(ctypes.c_double)()
    lib.b3GetStatusActualState(status, None, None, None, None, ctypes.byref(q), ctypes.byref(u), None)
    pos, orn = pb.getBasePositionAndOrientation(body, physicsClientId=cid)
    vel, omg = pb.getBaseVelocity(body, physicsClientId=cid)
    mine = [q[k] for k in range(7)] + [u[k] for k in range(6)]
    theirs = [*pos, *orn, *vel, *omg]
    for j, (jq, ju, _, _) in zip(joints, pb.getJointStates(body, joints, physicsClientId=cid)):
        info = pb.getJointInfo(body, j, physicsClientId=cid)
        mine += [q[info[3]], u[info[4]]]
        theirs += [jq, ju]
    if mine != theirs:
        return None
    return handle, addresses


def joint_indices(cid: int, body: int, joints) -> np.ndarray:
    """The position and velocity indices (2, n) of ``joints`` in the C API's state arrays (pybullet's
    ``getJointInfo`` qIndex and uIndex). ``cid``: the pybullet client id; ``body``: the body's unique id;
    ``joints``: joint indices."""
    info = [pb.getJointInfo(body, j, physicsClientId=cid) for j in joints]
    return np.array([[i[3] for i in info], [i[4] for i in info]], dtype=np.int64)


# --- calling C from numba: addresses held as int64, cast to pointers where they are used -------------------
def _c_function(restype, *argtypes):
    """An intrinsic ``call(address, args)`` that calls the C function at ``address`` (int64) with the tuple
    ``args``, cast to ``argtypes`` (``types.voidptr`` arguments given as int64 addresses); a pointer result
    comes back as int64. ``restype``: the numba type of the result (``types.void``, ``types.voidptr`` or a
    number); ``argtypes``: the numba types of the C arguments."""

    def value_type(context, t):
        return ir.IntType(8).as_pointer() if t == types.voidptr else context.get_value_type(t)

    @intrinsic
    def call(typingctx, address, args):
        if not isinstance(args, types.BaseTuple) or len(args) != len(argtypes):
            return None
        result = types.int64 if restype == types.voidptr else restype

        def codegen(context, builder, signature, llargs):
            fnty = ir.FunctionType(ir.VoidType() if restype == types.void else value_type(context, restype),
                                   [value_type(context, t) for t in argtypes])
            fn = builder.inttoptr(llargs[0], fnty.as_pointer())
            values = []
            for k, t in enumerate(argtypes):
                v = builder.extract_value(llargs[1], k)
                if t == types.voidptr:
                    v = builder.inttoptr(context.cast(builder, v, args[k], types.int64), value_type(context, t))
                else:
                    v = context.cast(builder, v, args[k], t)
                values.append(v)
            r = builder.call(fn, values)
            if restype == types.void:
                return context.get_dummy_value()
            return builder.ptrtoint(r, ir.IntType(64)) if restype == types.voidptr else r

        return result(address, args), codegen

    return call


@intrinsic
def _load(typingctx, address, index):
    """The double at ``address`` (int64) + 8 ``index``."""

    def codegen(context, builder, signature, llargs):
        ptr = builder.inttoptr(llargs[0], ir.DoubleType().as_pointer())
        return builder.load(builder.gep(ptr, [llargs[1]]))

    return types.float64(address, index), codegen


_VP, _I = types.voidptr, types.intc
_state_init = _c_function(_VP, _VP, _I)
_submit = _c_function(_VP, _VP, _VP)
_status_type = _c_function(_I, _VP)
_actual_state = _c_function(_I, _VP, _VP, _VP, _VP, _VP, _VP, _VP, _VP)
_joint_init = _c_function(_VP, _VP, _I, _I)
_set_torque = _c_function(_I, _VP, _I, types.float64)
_force_init = _c_function(_VP, _VP)
_force = _c_function(types.void, _VP, _I, _I, _VP, _VP, _I)
_torque = _c_function(types.void, _VP, _I, _I, _VP, _I)
_step_init = _c_function(_VP, _VP)


@njit(cache=True)
def van_block(fn, sm, body, torque_mode, world_frame, index, packed, grid, work, n, scratch, ptrs, rows, row, every,
              due, step0, dt):
    """``n`` steps of the fast step (:func:`fullcar_bullet.kernels.van_step_base`) through pybullet's C API:
    per step one state query, the compiled forces, the eleven joint torques (TORQUE_CONTROL), the base force
    at the drag's point and the base torque (world frame), and ``stepSimulation``; what
    ``VanSim.advance``'s Python loop does with six pybullet calls, in the same order. With ``due`` >= 0 the
    state is written to ``rows`` (``VanSim.record_samples``' layout, from row ``row`` on) at steps ``due``,
    ``due + every``, ... of the block, as ``VanSim._sample`` writes it. Returns (result code: OK,
    STATE_FAILED or STEP_FAILED; the step reached; the next free row).

    ``fn``: the C functions' addresses (``_FUNCTIONS`` order); ``sm``: the client handle; ``body``: the body;
    ``torque_mode``, ``world_frame``: pybullet's TORQUE_CONTROL and WORLD_FRAME; ``index``: the state
    joints' position and velocity indices (2, 11; :func:`joint_indices`); ``packed``, ``grid``, ``work``:
    as in :func:`fullcar_bullet.kernels.van_step_base` (the work array's drag and its point [N, m] set for
    the block); ``n``: steps; ``scratch``: 9 floats' room for the C calls; ``ptrs``: 2 int64s' room (where
    the C API leaves the addresses of the state's positions and velocities); ``rows``: the samples' rows;
    ``row``: the first free row; ``every``: steps per sample; ``due``: the block's step of the first sample
    (-1: no samples); ``step0``: the steps before the block; ``dt``: the physics step [s].
    """
    qi, ui = index[0], index[1]
    p_addr = np.int64(ptrs.ctypes.data)  # where b3GetStatusActualState writes the addresses of the state's q and qdot
    s_addr = np.int64(scratch.ctypes.data)
    out = work[W_OUT:W_OUT + OUT_SIZE]
    n_out = rows.shape[1] - SAMPLE_HEAD
    a = W_AERO_F
    scratch[3], scratch[4], scratch[5] = work[a + 3], work[a + 4], work[a + 5]  # the drag's point
    for j in range(n):
        status = _submit(fn[F_SUBMIT], (sm, _state_init(fn[F_STATE_INIT], (sm, body))))
        if _status_type(fn[F_STATUS_TYPE], (status,)) != STATE_COMPLETED:
            return STATE_FAILED, j, row
        _actual_state(fn[F_ACTUAL_STATE], (status, 0, 0, 0, 0, p_addr, p_addr + 8, 0))
        qa, ua = ptrs[0], ptrs[1]
        bp = (_load(qa, 0), _load(qa, 1), _load(qa, 2))
        bo = (_load(qa, 3), _load(qa, 4), _load(qa, 5), _load(qa, 6))
        bv = (_load(ua, 0), _load(ua, 1), _load(ua, 2))
        bw = (_load(ua, 3), _load(ua, 4), _load(ua, 5))
        if j == due:  # the state after the step before, as VanSim._sample writes it
            r = rows[row]
            r[0] = (step0 + j) * dt
            r[1], r[2], r[3] = bp
            r[4], r[5], r[6], r[7] = bo
            r[8], r[9], r[10] = bv
            r[11], r[12], r[13] = bw
            for k in range(11):
                r[14 + k] = _load(qa, qi[k])
            r[25], r[26] = work[a], work[a + 1]
            for k in range(n_out):
                r[SAMPLE_HEAD + k] = out[k]
            row += 1
            due += every
        forces, base_f, base_t = van_step_base(
            packed, grid, work, _load(qa, qi[0]), _load(ua, ui[0]), _load(qa, qi[1]), _load(ua, ui[1]),
            _load(qa, qi[2]), _load(ua, ui[2]), _load(qa, qi[3]), _load(ua, ui[3]), _load(ua, ui[4]),
            _load(ua, ui[5]), _load(ua, ui[6]), _load(ua, ui[7]), _load(qa, qi[8]), _load(ua, ui[8]),
            _load(qa, qi[9]), _load(ua, ui[9]), _load(qa, qi[10]), _load(ua, ui[10]), bp, bo, bv, bw)
        cmd = _joint_init(fn[F_JOINT_INIT], (sm, body, torque_mode))
        for k in range(11):
            _set_torque(fn[F_SET_TORQUE], (cmd, ui[k], forces[k]))
        _submit(fn[F_SUBMIT], (sm, cmd))
        scratch[0], scratch[1], scratch[2] = base_f
        scratch[6], scratch[7], scratch[8] = base_t
        # the force and the torque in two commands, as pybullet sends them: the C API stores a command's second
        # entry over its first (b3ApplyExternalForce writes m_forcesAndTorques[index + i], the server reads
        # [3 index + i])
        cmd = _force_init(fn[F_FORCE_INIT], (sm,))
        _force(fn[F_FORCE], (cmd, body, -1, s_addr, s_addr + 24, world_frame))
        _submit(fn[F_SUBMIT], (sm, cmd))
        cmd = _force_init(fn[F_FORCE_INIT], (sm,))
        _torque(fn[F_TORQUE], (cmd, body, -1, s_addr + 48, world_frame))
        _submit(fn[F_SUBMIT], (sm, cmd))
        status = _submit(fn[F_SUBMIT], (sm, _step_init(fn[F_STEP_INIT], (sm,))))
        if _status_type(fn[F_STATUS_TYPE], (status,)) != STEP_COMPLETED:
            return STEP_FAILED, j, row
    return OK, n, row


# read_state's layout: the base's position, quaternion, velocity and angular velocity, the joints' positions
# and rates, the wheels' poses
(S_POS, S_ORN, S_VEL, S_OMG, S_Q, S_U, S_WHEELS, S_SIZE) = (0, 3, 7, 10, 13, 24, 35, 63)


@njit(cache=True)
def read_state(fn, sm, body, index, kin, ptrs, buf):
    """One state query through pybullet's C API: fills ``buf`` (``S_*``) with the base's position [m],
    quaternion (x, y, z, w), velocity [m/s] and angular velocity [rad/s] (world frame), the eleven state
    joints' positions and rates (``VanSim``'s ``state_j``: [m, rad], [m/s, rad/s]), and the wheels' poses FL,
    FR, RL, RR (x, y, z [m], qx, qy, qz, qw; :func:`fullcar_bullet.kernels.wheel_poses`' arithmetic). What
    ``getBasePositionAndOrientation``, ``getBaseVelocity`` and ``getJointStates`` give, in one query. Returns
    OK or STATE_FAILED.

    ``fn``, ``sm``, ``body``, ``index``, ``ptrs``: as in :func:`van_block`; ``kin``: the kinematics
    (:func:`fullcar_bullet.kernels.pack_kinematics`); ``buf``: ``S_SIZE`` floats.
    """
    p_addr = np.int64(ptrs.ctypes.data)
    status = _submit(fn[F_SUBMIT], (sm, _state_init(fn[F_STATE_INIT], (sm, body))))
    if _status_type(fn[F_STATUS_TYPE], (status,)) != STATE_COMPLETED:
        return STATE_FAILED
    _actual_state(fn[F_ACTUAL_STATE], (status, 0, 0, 0, 0, p_addr, p_addr + 8, 0))
    qa, ua = ptrs[0], ptrs[1]
    for k in range(7):
        buf[S_POS + k] = _load(qa, k)
    for k in range(6):
        buf[S_VEL + k] = _load(ua, k)
    qi, ui = index[0], index[1]
    for k in range(11):
        buf[S_Q + k] = _load(qa, qi[k])
        buf[S_U + k] = _load(ua, ui[k])
    q = buf[S_Q:S_Q + 11]
    poses = four_wheel_poses(kin, (buf[0], buf[1], buf[2]), (buf[3], buf[4], buf[5], buf[6]), q[0], q[1], q[2], q[3],
                             q[4], q[5], q[6], q[7], q[8], q[9], q[10])
    for i in range(4):
        for m in range(7):
            buf[S_WHEELS + 7 * i + m] = poses[i][m]
    return OK


_I8, _F8 = types.int64, types.float64


@lru_cache(maxsize=1)
def van_block_entry():
    """The compiled :func:`van_block` as its bare entry point, for the argument types ``VanSim`` passes (the
    dispatcher's typing of eighteen arguments cost about a microsecond a block)."""
    sig = (_I8[::1], _I8, _I8, _I8, _I8, _I8[:, ::1], _F8[::1], _F8[:, ::1], _F8[::1], _I8, _F8[::1], _I8[::1],
           _F8[:, ::1], _I8, _I8, _I8, _I8, _F8)
    van_block.compile(sig)
    return van_block.overloads[sig].entry_point


@lru_cache(maxsize=1)
def read_state_entry():
    """The compiled :func:`read_state` as its bare entry point, for the argument types ``VanSim`` passes."""
    sig = (_I8[::1], _I8, _I8, _I8[:, ::1], _F8[::1], _I8[::1], _F8[::1])
    read_state.compile(sig)
    return read_state.overloads[sig].entry_point
