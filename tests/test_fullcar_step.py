"""The full car's compiled step (fullcar_bullet.kernels.van_step) against the plain implementation, the
road it looks up and the wheels it finds from the base's state (van_step_base) against pybullet's ray test
and forward kinematics.

Evidence kind: reference comparison on recorded states. A steered, braked van on a heightfield (several
rays per wheel, wheels lifting over the bumps) and on the flat (one ray) is stopped at several instants;
at each, pybullet's own joint, link and ray results go through the compiled step and through the plain
Python path built from the characteristic objects (``front_strut_forces``, ``rear_axle_forces``: the
``SuspensionLeg`` and ``AntiRollBar`` objects the lumped models use) and the interpreted tyre
(``wheel_force.py_func``). With the linear set the two agree to round-off; with the nonlinear set the
compiled legs use the packed exp damper, tabulated to 1e-6 of the force (lumped.models.kernels.pack), so
the suspension forces agree to that.

The step looks the road up in the ground's own description (kernels.road_from_ground) instead of casting
rays; on the same recorded states, and on random points of an ISO 8608 heightfield with its flat slabs,
that agrees with pybullet's rayTestBatch to round-off in height, and in the normal except on the edges
between two triangles (where either triangle's normal is a valid answer).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fullcar_bullet import kernels as K
from fullcar_bullet import world
from fullcar_bullet._bullet import pb
from fullcar_bullet.kernels import wheel_force
from fullcar_bullet.sim import Ground, VanSim, _wheel_out, front_strut_forces, rear_axle_forces
from lumped.vehicle.description import load_vehicle
from lumped.vehicle.suspension_set import AxleSetting, SuspensionSet

LINEAR = SuspensionSet()
NONLINEAR = SuspensionSet("nonlinear", front=AxleSetting(spring="nonlinear", damper="nonlinear"),
                          rear=AxleSetting(spring="nonlinear", damper="nonlinear"))


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle()


def _plain(sim: VanSim, js, ls, hits, drive, slip):
    """The step's forces the plain way: the characteristic objects' closures and the interpreted tyre."""
    geo, n = sim.geometry, sim.rays_per_wheel
    front = front_strut_forces(sim.front_leg, sim.front_arb, geo.front)
    rear = rear_axle_forces(sim.rear_leg, sim.rear_arb, geo.rear)
    q_fl, q_fr, t_fl, t_fr = front(js[0][0], js[0][1], js[1][0], js[1][1])
    q_h, q_r, t_l, t_r = rear(js[2][0], js[2][1], js[3][0], js[3][1])
    c = sim._const
    wheels, torques, slip = [], [], list(slip)
    for i in range(4):
        (px, py, pz), (qx, qy, qz, qw), *_, (vx, vy, vz), (wx, wy, wz) = ls[i]
        mine = [h for h in hits[i * n:(i + 1) * n] if h[0] >= 0]
        if mine:
            hz = sum(h[3][2] for h in mine) / len(mine)
            nrm = np.sum([h[4] for h in mine], axis=0)
            nx, ny, nz = (nrm / np.linalg.norm(nrm)) if n > 1 else mine[0][4]
        else:
            hz, nx, ny, nz = pz - sim.ray_length, 0.0, 0.0, 1.0
        r = wheel_force.py_func(c.tyre_params, 1.0 if mine else 0.0, px, py, pz, qx, qy, qz, qw, vx, vy, vz,
                                wx, wy, wz, js[4 + i][1], hz, nx, ny, nz, 0.0, slip[i], slip[4 + i], drive[i],
                                c.sides[i])
        gx, gy, gz, fz, fx, fy, slip[i], slip[4 + i], tq, clear, mz = r
        wheels.append(((gx, gy, gz), (px, py, hz), (mz * nx, mz * ny, mz * nz), fz, fx, fy, mz,
                       clear if mine else sim.ray_length - sim.vehicle.tyre.unloaded_radius))
        torques.append(tq)
    return [q_fl, q_fr, q_h, q_r, *torques], wheels, [t_fl, t_fr, t_l, t_r], slip


def _drive(sim: VanSim, k: int) -> None:
    """Control block ``k`` of a steered, driven and now and then braked run."""
    steer = 0.06 * math.sin(0.7 * k)
    sim.set_controls(steer, steer, 800.0 if k % 3 else 0.0, 2500.0 if k % 5 == 4 else 0.0)
    sim.advance(10)


def _state_now(sim: VanSim):
    """(js, ls, hits, slip): pybullet's joint, link and ray results now, and the slip states."""
    c = sim._const
    js = pb.getJointStates(sim.body, c.state_j, physicsClientId=sim.cid)
    ls = pb.getLinkStates(sim.body, c.wheel_l, computeLinkVelocity=1, computeForwardKinematics=1,
                          physicsClientId=sim.cid)
    if sim.rays_per_wheel == 1:
        frm = [w[0] for w in ls]
        to = [(x, y, z - sim.ray_length) for x, y, z in frm]
    else:
        frm, to = sim._ray_points(ls)
    hits = pb.rayTestBatch(frm, to, physicsClientId=sim.cid)
    return js, ls, hits, sim._slip.tolist()


def _recorded_states(sim: VanSim, blocks: int):
    """(js, ls, hits, slip) at the end of each of ``blocks`` control blocks of a steered, braked run."""
    states = []
    for k in range(blocks):
        _drive(sim, k)
        states.append(_state_now(sim))
    return states


def _steer_states(js):
    """The steering angles and rates and the spin angles of ``js`` (VanSim's joint order) as van_core reads them."""
    return (js[8][0], js[8][1], js[9][0], js[9][1], js[10][0], js[10][1], js[4][0], js[5][0], js[6][0], js[7][0])


def _args(sim: VanSim, js, ls):
    c = sim._const
    args = [c.tyre_params, c.van, c.leg_f, c.leg_r]
    args += [js[0][0], js[0][1], js[1][0], js[1][1], js[2][0], js[2][1], js[3][0], js[3][1]]
    args += [js[4 + i][1] for i in range(4)] + [_steer_states(js)]
    for s in ls:
        args += [s[0], s[1], s[6], s[7]]
    return args


def _base_args(sim: VanSim, js):
    """The joint and base states as kernels.van_step_base reads them (VanSim's joint order)."""
    (bp, bo), (bv, bw) = (pb.getBasePositionAndOrientation(sim.body, physicsClientId=sim.cid),
                          pb.getBaseVelocity(sim.body, physicsClientId=sim.cid))
    q = [j[0] for j in js]
    v = [j[1] for j in js]
    return (q[0], v[0], q[1], v[1], q[2], v[2], q[3], v[3], v[4], v[5], v[6], v[7], q[8], v[8], q[9], v[9], q[10],
            v[10], bp, bo, bv, bw)


def _compiled(sim: VanSim, js, ls, hits, drive, slip):
    """The compiled step on the recorded rays, in the reference mode (joint forces without the tyre loads)."""
    c = sim._const
    slip = np.array(slip)
    out = np.zeros(K.OUT_SIZE)
    ctl = K.pack_steer(sim.dt, (1.0, 1.0, 1.0), (0.0, 0.0, 0.0), True, 0.8, 0.1, reference=True)
    joint, _, _, wheels = K.van_step_entry(sim.rays_per_wheel)(*_args(sim, js, ls), hits, drive, (0.0,) * 4, c.sides,
                                                               ctl, (0.0,) * 3, (0.0,) * 3, slip, out)
    return joint, wheels, out, slip


@pytest.mark.parametrize("suspension, rel", [(LINEAR, 1e-11), (NONLINEAR, 1e-6)], ids=["linear", "nonlinear"])
@pytest.mark.parametrize("rays", [1, 5])
def test_compiled_step_matches_the_plain_forces(vehicle, suspension, rel, rays):
    ground = Ground()
    if rays > 1:  # a pothole under the left front wheel, which leaves the road over it
        xs, ys = -5.0 + 0.05 * np.arange(500), -3.0 + 0.25 * np.arange(25)
        h = np.where((xs[:, None] > 2.2) & (xs[:, None] < 3.4) & (ys[None, :] > 0.0), -0.12, 0.0)
        ground = Ground(world.HeightfieldSpec(x0=-5.0, y0=-3.0, dx=0.05, dy=0.25, h=h), ray_cast=True)
    sim = VanSim(vehicle, suspension, 1e-3, ground=ground, speed=15.0, rays_per_wheel=rays)
    try:
        drive = (0.0, 0.0, 310.0, 310.0)
        lifted = 0
        for js, ls, hits, slip in _recorded_states(sim, 16):
            joint, wheels, out, new_slip = _compiled(sim, js, ls, hits, drive, slip)
            ref_joint, ref_wheels, ref_travel, ref_slip = _plain(sim, js, ls, hits, drive, slip)
            scale = max(abs(f) for f in ref_joint[:4])
            # suspension: the packed legs (exp dampers tabulated) against the objects' force laws
            assert np.allclose(joint[:4], ref_joint[:4], rtol=rel, atol=rel * scale)
            # the tyres are the same code compiled and interpreted: round-off
            assert np.allclose(joint[4:8], ref_joint[4:], rtol=1e-11, atol=1e-9)
            assert joint[8:] == (0.0, 0.0, 0.0)  # the servos are off in the reference mode
            assert np.allclose(out[K.OUT_TRAVEL:K.OUT_TRAVEL + 4], ref_travel, rtol=1e-12, atol=1e-15)
            assert np.allclose(new_slip, ref_slip, rtol=1e-11, atol=1e-15)
            for i, (w, r) in enumerate(zip(wheels, ref_wheels)):
                for a, b in zip(w[:3], r[:3]):
                    assert np.allclose(a, b, rtol=1e-11, atol=1e-8), (i, a, b)
                assert w[3] == pytest.approx(r[3], rel=1e-11, abs=1e-9)
                got = [out[K.OUT_FZ + i], out[K.OUT_FX + i], out[K.OUT_FY + i], out[K.OUT_MZ + i], out[K.OUT_CLEAR + i]]
                assert np.allclose(got, r[3:], rtol=1e-11, atol=1e-9)
                lifted += r[3] == 0.0
            loaded = [w[0] for w in ref_wheels if w[3] > 0.0]
            assert out[K.OUT_SUM_FX] == pytest.approx(sum(f[0] for f in loaded), rel=1e-11, abs=1e-9)
        if rays > 1:
            assert lifted > 0  # the bump made a wheel leave the road: that branch was compared too
    finally:
        sim.close()


def _ground_cases():
    xs, ys = -5.0 + 0.05 * np.arange(500), -3.0 + 0.25 * np.arange(25)
    # the pothole of test_compiled_step_matches_the_plain_forces (sloped sides, a wheel leaves the road)
    pothole = np.where((xs[:, None] > 2.2) & (xs[:, None] < 3.4) & (ys[None, :] > 0.0), -0.12, 0.0)
    return [(None, 1), (None, 5), (pothole, 1), (pothole, 5)]


@pytest.mark.parametrize("h, rays", _ground_cases(), ids=["plane-1", "plane-5", "field-1", "field-5"])
def test_road_lookup_matches_the_ray_test(vehicle, h, rays):
    # rays: pybullet builds the heightfield only for a ground that is ray-cast
    ground = Ground(ray_cast=True) if h is None else Ground(world.HeightfieldSpec(x0=-5.0, y0=-3.0, dx=0.05,
                                                                                 dy=0.25, h=h), ray_cast=True)
    sim = VanSim(vehicle, LINEAR, 1e-3, ground=ground, speed=15.0, rays_per_wheel=rays)
    try:
        c = sim._const
        over = 0
        for _, ls, hits, _ in _recorded_states(sim, 16):
            by_rays, looked_up = np.empty(20), np.empty(20)
            K.road_from_hits(hits, by_rays)
            for i in range(4):
                K.road_from_ground(c.ground, c.grid, c.ray_offsets, sim.ray_length, ls[i][0], ls[i][1], i, looked_up)
            by_rays, looked_up = by_rays.reshape(4, 5), looked_up.reshape(4, 5)
            assert np.array_equal(by_rays[:, 0], looked_up[:, 0])  # the same wheels in contact
            assert np.allclose(by_rays[:, 1:], looked_up[:, 1:], rtol=0.0, atol=1e-9)
            over += int(np.sum((by_rays[:, 0] > 0.0) & (by_rays[:, 1] < -0.01)))
        assert h is None or over > 0  # a wheel was over the pothole (rays on its floor or sides)
    finally:
        sim.close()


def test_ground_lookup_matches_the_ray_test_on_a_road(vehicle):
    from lumped.excitation import road_from_dict

    road = road_from_dict({"type": "iso8608", "road_class": "D", "length": 60.0, "seed": 3},
                          context={"track_width": 1.5})
    spec = world.road_heightfield(road, 10.0, 70.0, -1.75, 1.75, 1.5, dx=0.05, dy=0.25, s0=10.0)
    sim = VanSim(vehicle, LINEAR, 1e-3, ground=Ground(spec, ray_cast=True), start=(0.0, 0.0, 0.0))
    try:
        rng = np.random.default_rng(7)
        # over the heightfield, the slabs before and after it, and beside it (no ground: the ray misses)
        xs, ys = rng.uniform(0.0, 80.0, 3000), rng.uniform(-2.5, 2.5, 3000)
        hits = pb.rayTestBatch([(x, y, 0.5) for x, y in zip(xs, ys)], [(x, y, -0.5) for x, y in zip(xs, ys)],
                               physicsClientId=sim.cid)
        c = sim._const
        dz, dn, misses = [], [], 0
        for x, y, hit in zip(xs, ys, hits):
            found, z, nx, ny, nz = K.ground_at(c.ground, c.grid, x, y)
            assert found == (hit[0] >= 0), (x, y)
            if not found:
                misses += 1
                continue
            dz.append(abs(z - hit[3][2]))
            dn.append(max(abs(a - b) for a, b in zip((nx, ny, nz), hit[4])))
        assert misses > 100
        assert max(dz) < 1e-7 and np.quantile(dz, 0.99) < 1e-12
        assert np.mean(np.array(dn) > 1e-8) < 0.01  # normals differ only on the triangles' shared edges
    finally:
        sim.close()


def test_wheel_states_from_the_base_are_pybullets_link_states(vehicle):
    """kernels.carrier_states (the wheels from the base's state and the joints', what the step uses instead
    of getLinkStates) against pybullet's own forward kinematics, on recorded states of a steered, braked van
    rolling over a heightfield (struts, rear heave, roll and roll steer all moving): the wheel centres and
    their velocities, and the wheels' orientations and angular velocities (the carrier's with the spin about
    its y axis), to round-off; so are measure()'s wheel poses."""
    field = 0.03 * np.sin(1.1 * (-5.0 + 0.05 * np.arange(500)))[:, None] * np.linspace(-1.0, 1.0, 25)[None, :]
    sim = VanSim(vehicle, NONLINEAR, 1e-3, ground=Ground(world.HeightfieldSpec(x0=-5.0, y0=-3.0, dx=0.05, dy=0.25,
                                                                              h=field)), speed=12.0)
    try:
        c = sim._const
        worst = np.zeros(4)
        moved = np.zeros(11)
        for k in range(14):
            _drive(sim, k)
            js = pb.getJointStates(sim.body, c.state_j, physicsClientId=sim.cid)
            ls = pb.getLinkStates(sim.body, c.wheel_l, computeLinkVelocity=1, computeForwardKinematics=1,
                                  physicsClientId=sim.cid)
            a = _base_args(sim, js)
            wheels = K.carrier_states(c.kinematics, *a[18:], *a[:8], *a[12:18])
            for i, (p, o, v, w) in enumerate(wheels):
                phi, phid = js[4 + i][:2]
                orn = np.array(K._qmul(o, (0.0, math.sin(0.5 * phi), 0.0, math.cos(0.5 * phi))))
                axis = K._columns(o)[1]
                err = [np.max(np.abs(np.subtract(p, ls[i][0]))),
                       min(np.max(np.abs(orn - ls[i][1])), np.max(np.abs(orn + ls[i][1]))),
                       np.max(np.abs(np.subtract(v, ls[i][6]))),
                       np.max(np.abs(np.add(w, np.multiply(phid, axis)) - ls[i][7]))]
                worst = np.maximum(worst, err)
            # measure()'s wheel poses (kernels.wheel_poses) are these frames (the wheels' centres of mass are on
            # their link origins; ls' link frames themselves come rounded to float32)
            for i, pose in enumerate(sim.measure().wheel_poses):
                link = np.array(ls[i][0] + ls[i][1])
                err = [np.max(np.abs(np.subtract(pose[:3], link[:3]))),
                       min(np.max(np.abs(np.subtract(pose[3:], link[3:]))), np.max(np.abs(np.add(pose[3:], link[3:]))))]
                worst[:2] = np.maximum(worst[:2], err)
            moved = np.maximum(moved, np.abs([j[0] for j in js]))
        assert np.all(worst < [1e-13, 1e-13, 1e-12, 1e-11]), worst  # [m], [-], [m/s], [rad/s]
        assert np.all(moved[[0, 1, 2, 3, 8, 9, 10]] > 1e-4), moved  # every joint of the chains was exercised
    finally:
        sim.close()


def test_tyre_loads_as_joint_forces_are_bullets_jacobian_transpose(vehicle):
    """kernels.joint_loads against J^T (G, M) with the Jacobians pybullet itself computes
    (calculateJacobian, whose columns a floating base's multibody gets in the base frame), wheel by wheel
    at its contact point, on recorded states of a steered, rolling van
    with the rear axle rolling and steering (the servos' torque limits set to zero, so only the tyre loads
    are projected)."""
    ground = Ground(world.HeightfieldSpec(x0=-5.0, y0=-3.0, dx=0.05, dy=0.25,
                                          h=0.02 * np.sin(1.3 * (-5.0 + 0.05 * np.arange(500)))[:, None]
                                          * np.linspace(-1.0, 1.0, 25)[None, :]), ray_cast=True)
    sim = VanSim(vehicle, LINEAR, 1e-3, ground=ground, speed=15.0)
    try:
        c = sim._const
        n = pb.getNumJoints(sim.body, physicsClientId=sim.cid)
        checked = 0
        for k in range(12):
            _drive(sim, k)
            js, ls, hits, slip = _state_now(sim)
            # the step as it runs: the wheels from the base's state, the road looked up
            work = np.zeros(K.W_SIZE)
            work[K.W_CTL:K.W_CTL + K.C_SIZE] = K.pack_steer(sim.dt, (1.0, 1.0, 1.0), (0.0, 0.0, 0.0), True,
                                                            sim.geometry.rear.half_track, sim.geometry.front.tilt)
            work[K.W_SLIP:K.W_SLIP + 8] = slip
            aero_f, aero_p = (-310.0, 12.0, 0.0), tuple(ls[0][0])
            work[K.W_DRIVE:K.W_DRIVE + 4] = (0.0, 0.0, 310.0, 310.0)
            work[K.W_AERO_F:K.W_AERO_F + 3], work[K.W_AERO_P:K.W_AERO_P + 3] = aero_f, aero_p
            joint, base_f, base_t = K.van_step_base_entry()(c.packed, c.grid, work, *_base_args(sim, js))
            out = work[K.W_OUT:K.W_OUT + K.OUT_SIZE]
            wheels = [_wheel_out(out, i) for i in range(4)]
            q_all = [pb.getJointState(sim.body, j, physicsClientId=sim.cid)[0] for j in range(n)]
            base = pb.getBasePositionAndOrientation(sim.body, physicsClientId=sim.cid)[1]
            to_base = np.array(pb.getMatrixFromQuaternion(base)).reshape(3, 3).T
            ref = np.zeros(6 + n)
            force_sum, moment_sum = np.array(aero_f), np.zeros(3)
            for i, (g, point, torque, fz) in enumerate(wheels):
                if fz <= 0.0:
                    continue
                centre, orn = np.array(ls[i][0]), ls[i][1]
                rot = np.array(pb.getMatrixFromQuaternion(orn)).reshape(3, 3)
                local = tuple(rot.T @ (np.array(point) - centre))
                jl, ja = pb.calculateJacobian(sim.body, c.wheel_l[i], local, q_all, [0.0] * n, [0.0] * n,
                                              physicsClientId=sim.cid)
                ref += np.array(jl).T @ (to_base @ g) + np.array(ja).T @ (to_base @ torque)
                force_sum += g
                moment_sum += np.cross(np.array(point) - aero_p, g) + np.array(torque)
            # joint order of VanSim's torque array: struts, heave, roll, spins, front steering, rear steer
            ours = np.zeros(n)
            internal = _compiled(sim, js, ls, hits, (0.0, 0.0, 310.0, 310.0), slip)[0]  # suspension, drive
            ours[c.torque_j] = np.array(joint) - np.array(internal)
            scale = np.max(np.abs(ref[6:]))
            assert np.allclose(ours, ref[6:], rtol=1e-9, atol=1e-9 * scale), (ours, ref[6:])
            assert np.allclose(base_f, force_sum, rtol=1e-12, atol=1e-9)
            assert np.allclose(base_t, moment_sum, rtol=1e-12, atol=1e-9)
            checked += 1
        assert checked == 12
    finally:
        sim.close()


def test_fast_step_runs_the_lane_change_as_the_reference_step(vehicle, monkeypatch):
    """The ISO 3888-1 lane change with the step as it runs (the road looked up, the tyre loads as joint
    forces and a base wrench, servo steering) against the reference step (rays, each tyre's force and
    aligning torque applied at the wheel, Bullet's velocity motors steering). Not bit-equal: the servos
    follow the steering ramp within a step or two where the motors reach it at once. Measured on the
    shipped vehicle: roll, yaw rate and lateral acceleration within 0.3 % of their peaks, wheel loads within
    0.1 % of the largest."""
    import dataclasses

    from fullcar_bullet import run_manoeuvre, runner

    fast = run_manoeuvre("iso3888_1_dlc", LINEAR, vehicle=vehicle)

    def reference_sim(self, **kw):
        kw["ground"] = dataclasses.replace(kw.get("ground") or self.ground(), ray_cast=True)
        return VanSim(self.vehicle, self.suspension, self.dt, rays_per_wheel=self.m["simulation"]["rays_per_wheel"],
                      reference_step=True, **kw)

    monkeypatch.setattr(runner._Context, "sim", reference_sim)
    ref = run_manoeuvre("iso3888_1_dlc", LINEAR, vehicle=vehicle)
    assert fast.summary["passed"] and ref.summary["passed"]
    assert np.array_equal(fast.t, ref.t)
    for name, tol in (("roll", 0.01), ("yaw_rate", 0.01), ("ay", 0.01), ("Fz", 0.005)):
        a, b = np.asarray(fast[name]), np.asarray(ref[name])
        assert np.max(np.abs(a - b)) <= tol * np.max(np.abs(b)), name
    assert fast.summary["peak_roll"] == pytest.approx(ref.summary["peak_roll"], rel=2e-3)


def test_fast_step_gives_the_ride_metrics_of_the_reference_step(vehicle, monkeypatch):
    """A short ISO 8608 ride run (6 s, five points per wheel on the heightfield, 500 Hz samples) with the step
    as it runs (the road looked up in the grid) against the reference step on Bullet's heightfield and
    rays: the seat's ISO 2631-1 values and the wheel-load measures within 1 %."""
    import dataclasses

    from fullcar_bullet import run_manoeuvre, runner

    fast = run_manoeuvre("ride_iso8608", LINEAR, vehicle=vehicle, shorten=0.3)

    def reference_sim(self, **kw):
        kw["ground"] = dataclasses.replace(kw.get("ground") or self.ground(), ray_cast=True)
        return VanSim(self.vehicle, self.suspension, self.dt, rays_per_wheel=self.m["simulation"]["rays_per_wheel"],
                      reference_step=True, **kw)

    monkeypatch.setattr(runner._Context, "sim", reference_sim)
    ref = run_manoeuvre("ride_iso8608", LINEAR, vehicle=vehicle, shorten=0.3)
    compared = 0
    for key, value in ref.summary.items():
        if isinstance(value, float) and (key.startswith("seat_") or "dlc" in key or "a_w" in key):
            assert fast.summary[key] == pytest.approx(value, rel=0.01, abs=1e-9), key
            compared += 1
    assert compared >= 5


def _both_loops(monkeypatch, *args, **kwargs):
    """The run of ``run_manoeuvre(*args, **kwargs)`` with the blocks compiled on pybullet's C API
    (fullcar_bullet.bullet_api), checked to be the path taken, and with the Python step loop."""
    from fullcar_bullet import bullet_api, run_manoeuvre

    sim = VanSim(load_vehicle(), LINEAR, 1e-3)
    found = sim._const.direct is not None
    sim.close()
    if not found:
        pytest.skip("pybullet's client handle is not found in this build (the Python loop runs)")
    taken = []
    original = bullet_api.van_block_entry()  # what VanSim calls (the compiled block's bare entry point)

    def van_block(*a):
        taken.append(a[9])
        return original(*a)

    monkeypatch.setattr(bullet_api, "van_block_entry", lambda: van_block)
    direct = run_manoeuvre(*args, **kwargs)
    assert sum(taken) > 1000  # the steps went through the compiled block
    monkeypatch.setattr(bullet_api, "direct_client", lambda *a: None)
    return direct, run_manoeuvre(*args, **kwargs)


def _assert_same_record(a, b):
    np.testing.assert_array_equal(a.t, b.t)
    for name in b.signals:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    np.testing.assert_array_equal(a.body_pose, b.body_pose)
    np.testing.assert_array_equal(a.wheel_poses, b.wheel_poses)
    assert a.summary == b.summary


def test_the_c_api_block_runs_the_lane_change_as_the_python_loop(vehicle, monkeypatch):
    """The ISO 3888-1 lane change with each control block compiled whole on pybullet's C API (one state query
    a step, no Python objects) and with the Python loop of pybullet calls: the same commands in the same
    order, so every channel and the summary bit-identical."""
    direct, loop = _both_loops(monkeypatch, "iso3888_1_dlc", LINEAR, vehicle=vehicle)
    assert direct.summary["passed"]
    _assert_same_record(direct, loop)


def test_the_c_api_block_samples_the_ride_as_the_python_loop(vehicle, monkeypatch):
    """A short ride (heightfield, five points per wheel, the 500 Hz samples written inside the compiled
    block) the two ways: bit-identical records and ride metrics."""
    direct, loop = _both_loops(monkeypatch, "ride_iso8608", NONLINEAR, vehicle=vehicle, shorten=0.15)
    assert direct.t.size > 1000
    _assert_same_record(direct, loop)


def test_the_c_client_handle_is_checked(vehicle):
    """direct_client answers None for a client id that is not connected or out of range, and for a body whose
    state does not match (the handle is only used once pybullet's own queries agree with it)."""
    from fullcar_bullet import bullet_api

    sim = VanSim(vehicle, LINEAR, 1e-3)
    try:
        if sim._const.direct is None:
            pytest.skip("pybullet's client handle is not found in this build (the Python loop runs)")
        assert bullet_api.direct_client(-1, sim.body, sim._const.state_j) is None
        assert bullet_api.direct_client(bullet_api.MAX_PHYSICS_CLIENTS, sim.body, sim._const.state_j) is None
        assert bullet_api.direct_client(1000, sim.body, sim._const.state_j) is None  # not connected
        other = pb.connect(pb.DIRECT)
        try:  # a client with no such body
            assert bullet_api.direct_client(other, sim.body, sim._const.state_j) is None
        finally:
            pb.disconnect(physicsClientId=other)
    finally:
        sim.close()


def test_the_c_api_can_be_switched_off(vehicle, monkeypatch):
    """SUSPOPT_BULLET_C_API=0 makes the van step through pybullet's Python functions (the plain loop)."""
    from fullcar_bullet import bullet_api

    monkeypatch.setenv(bullet_api.SWITCH, "0")
    sim = VanSim(vehicle, LINEAR, 1e-3)
    try:
        assert sim._const.direct is None
        sim.set_controls(0.0, 0.0, 100.0, 0.0)
        sim.advance(5)
        assert sim.steps == 5
    finally:
        sim.close()


def test_the_per_sample_sideslip_and_lift_are_the_array_functions_bit_for_bit():
    """The fishhook checks each 100 Hz sample with plain-float versions of the sideslip angle and the two-wheel
    lift (runner.sample_sideslip, runner.sample_two_wheel_lift); they give the array functions' values bit
    for bit, also at the edges (below the minimum speed, zeros of either sign, NaN, equal clearances), and
    the loss-of-control test (runner.sideslip_beyond) their verdict, also at limits one bit either side."""
    from fullcar_bullet.runner import sample_sideslip, sample_two_wheel_lift, sideslip_beyond
    from lumped.evaluation.handling import sideslip_angle, two_wheel_lift

    rng = np.random.default_rng(11)
    v = rng.normal(0.0, 20.0, size=(20000, 2))
    v[:500] *= 0.04  # around the minimum speed
    yaw = rng.uniform(-4.0, 4.0, size=20000)
    for (vx, vy), psi in zip(v.tolist(), yaw.tolist()):
        a, b = sample_sideslip(vx, vy, psi), sideslip_angle(vx, vy, psi)
        assert type(a) is type(b) and np.float64(a).tobytes() == np.float64(b).tobytes()
        for limit in (0.0, 0.3, abs(b), np.nextafter(abs(b), 0.0), np.nextafter(abs(b), 1.0)):
            assert sideslip_beyond(vx, vy, psi, float(limit)) == (abs(b) > limit)
    c = rng.normal(0.0, 0.05, size=(20000, 4))
    c[:50] = 0.0
    c[50:100, 1] = -0.0
    c[100:150, 2] = np.nan
    c[150:200, 3] = c[150:200, 1]
    for row in c.tolist():
        a, b = sample_two_wheel_lift(row), two_wheel_lift(row)
        assert type(a) is type(b) and np.float64(a).tobytes() == np.float64(b).tobytes()
