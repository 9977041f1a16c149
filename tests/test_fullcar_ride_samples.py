"""The ride's 500 Hz samples taken inside the step loop (``VanSim.record_samples``, issue 18's speed target)
are the states ``VanSim.measure()`` reads at the same instants: a sample after step i is the state at the
start of step i + 1, with step i's tyre and suspension outputs. The reference here is measure() itself,
called after every stepSimulation of the same run, so the comparison holds whatever the step does.
"""

import math

import numpy as np
import pytest

from fullcar_bullet import bullet_api, run_manoeuvre
from fullcar_bullet._bullet import pb
from fullcar_bullet.kernels import OUT_CLEAR, OUT_FX, OUT_FY, OUT_FZ, OUT_SUM_FX, OUT_SUM_FY, OUT_TRAVEL
from fullcar_bullet.manoeuvres import load_manoeuvre
from fullcar_bullet.ride import evaluate_ride
from fullcar_bullet.run_record import RunHeader
from fullcar_bullet.runner import ride_stretch
from fullcar_bullet.sampling import UNITS, Session
from fullcar_bullet.sim import ROW_VEL, Measurement, VanSim
from lumped.errors import SimulationError
from lumped.vehicle.suspension_set import SuspensionSet


def _short_ride():
    m = load_manoeuvre("ride_iso8608").to_dict()
    m["road"] = {"type": "iso8608", "road_class": "C", "length": 90.0, "seed": 2010, "start_m": 20.0,
                 "friction": 1.0}
    m["speed"] = {"entry_kmh": 54.0}
    m["ride"] = {"duration_s": 4.0, "transient_cut_s": 2.0, "run_in_m": 10.0}
    return load_manoeuvre(m)


@pytest.fixture(scope="module")
def ride_and_reference(vehicle):
    """A 4 s ride, and measure() of its van after every stepSimulation at the sample instants (on the Python
    step loop, whose stepSimulation calls can be watched; the compiled one on pybullet's C API gives the same
    run bit for bit, tests/test_fullcar_step.py)."""
    mp = pytest.MonkeyPatch()
    box, ref = {}, []
    step, record = pb.stepSimulation, VanSim.record_samples

    def record_samples(self, every):
        box.update(sim=self, steps=self.steps, every=every)
        ref.append(self.measure())
        return record(self, every)

    def stepped(*args, **kwargs):
        step(*args, **kwargs)
        sim = box.get("sim")
        if sim is None:
            return
        box["steps"] += 1
        if box["steps"] % box["every"]:
            return
        # the state after this step as measure() reads it after a block: its time and this step's outputs
        saved = (sim.t, sim.last_Fz, sim.last_Fx, sim.last_Fy, sim.last_travel, sim.last_clearance,
                 sim.last_force, sim._measured)
        o = sim._out.tolist()
        sim.t = box["steps"] * sim.dt
        sim.last_Fz, sim.last_Fx, sim.last_Fy = o[OUT_FZ:OUT_FZ + 4], o[OUT_FX:OUT_FX + 4], o[OUT_FY:OUT_FY + 4]
        sim.last_travel, sim.last_clearance = o[OUT_TRAVEL:OUT_TRAVEL + 4], o[OUT_CLEAR:OUT_CLEAR + 4]
        sim.last_force = (o[OUT_SUM_FX] + sim.aero_force[0], o[OUT_SUM_FY] + sim.aero_force[1])
        ref.append(sim.measure())
        (sim.t, sim.last_Fz, sim.last_Fx, sim.last_Fy, sim.last_travel, sim.last_clearance, sim.last_force,
         sim._measured) = saved

    mp.setattr(VanSim, "record_samples", record_samples)
    mp.setattr(pb, "stepSimulation", stepped)
    mp.setattr(bullet_api, "direct_client", lambda *args: None)
    try:
        m = _short_ride()
        rec = run_manoeuvre(m, SuspensionSet(), vehicle=vehicle)
    finally:
        mp.undo()
    return m, rec, ref


def test_the_ride_samples_are_measure_at_the_same_instants(ride_and_reference, vehicle):
    """Every channel of the record equals the record of measure() at the same instants through
    Session.sample (the handling runs' path), and the ride metrics (ISO 2631 at the seat, the axle lines,
    the dynamic load coefficients and tyre force changes) agree within 1e-9."""
    m, rec, ref = ride_and_reference
    n = rec.t.size
    assert rec.summary["termination"] == "road completed" and n > 1500
    assert len(ref) >= n  # the reference runs on to the end of the run's last control block
    session = Session(RunHeader(rec.header.manoeuvre, "ref", rec.header.dt, rec.header.sample_dt, dict(UNITS),
                                rec.header.path, rec.header.cones, rec.header.vehicle_box, rec.header.wheel_radius,
                                rec.header.wheel_width))
    session.new_segment(m.name, 0.0)
    for i, meas in enumerate(ref[:n]):
        session.sample(meas, rec["steer_handwheel"][i], rec["target_speed"][i], rec["lateral_error"][i])
    expected = session.finish({})
    np.testing.assert_array_equal(rec.t, expected.t)
    for name, a in [*rec.signals.items(), ("body_pose", rec.body_pose)]:
        b = expected.signals[name] if name in expected.signals else getattr(expected, name)
        scale = max(1.0, float(np.max(np.abs(b))))
        assert np.max(np.abs(a - b)) <= 1e-12 * scale, name
    # the wheels' frames follow from the base and the joints the same way in both (kernels.wheel_frames for
    # the samples, kernels.wheel_poses in measure())
    np.testing.assert_array_equal(rec.wheel_poses, expected.wheel_poses)
    metrics = evaluate_ride(expected, vehicle, ride_stretch(m))
    assert len(metrics) > 30
    for key, value in metrics.items():
        if isinstance(value, float):
            assert rec.summary[key] == pytest.approx(value, rel=1e-9, abs=1e-15), key
        else:
            assert rec.summary[key] == value, key


def test_the_driver_holds_its_outputs_over_each_10_ms_block(ride_and_reference):
    """The driver and speed controller act every 10 ms (runner.CONTROL_DT), at a sample; the four samples
    inside a block carry the outputs of the block's start."""
    _, rec, _ = ride_and_reference
    hw = rec["steer_handwheel"]
    k = round(0.01 / rec.header.sample_dt)
    assert k == 5
    starts = hw[::k]
    assert np.all(hw == np.repeat(starts, k)[:hw.size])
    assert np.count_nonzero(np.diff(starts)) > 0.5 * (starts.size - 1)  # it does steer


def _measurements(n: int, seed: int = 3) -> list[Measurement]:
    rng = np.random.default_rng(seed)
    yaw = np.unwrap(np.linspace(3.0, 3.4, n)) - 2 * math.pi * (np.linspace(3.0, 3.4, n) > math.pi)  # crosses +-pi
    out = []
    for i in range(n):
        r = rng.normal(size=40)
        out.append(Measurement(
            t=0.002 * i, position=tuple(r[0:3]), orientation=tuple(r[3:7] / np.linalg.norm(r[3:7])), roll=r[7],
            pitch=r[8], yaw=float(yaw[i]), roll_rate=r[9], pitch_rate=r[10], yaw_rate=r[11],
            velocity=(10.0 + r[12], r[13], r[14]), speed=float(np.hypot(10.0 + r[12], r[13])), ax=r[15], ay=r[16],
            steer=(r[17], r[18]), Fz=tuple(4000.0 + 100.0 * r[19:23]), Fx=tuple(r[23:27]), Fy=tuple(r[27:31]),
            travel=tuple(r[31:35]), wheel_lift=(0.0, 1.0, 0.0, 0.0), clearance=tuple(r[35:39]),
            wheel_poses=tuple(tuple(rng.normal(size=7)) for _ in range(4))))
    return out


def test_a_block_of_samples_records_as_the_same_samples_one_by_one():
    """Session.add_samples (columns, driver outputs held from Session.control) gives the record that
    Session.sample gives one Measurement at a time, the yaw continued across +-pi alike."""
    ms = _measurements(300)
    controls = [(0.01 * k, 0.1 * k, 15.0, -0.001 * k) for k in range(7)]

    def header():
        return RunHeader("x", "s", 1e-3, 0.002, dict(UNITS), np.zeros((0, 2)), np.zeros((0, 2)), (4.0, 2.0, 2.0),
                         0.3, 0.2)

    one = Session(header())
    for m in ms:
        c = controls[min(int(round(m.t / 0.002)) // 5, len(controls) - 1)]
        one.sample(m, *c[1:])
    a = one.finish({})
    block = Session(header())
    fields = [f for f in Measurement.__dataclass_fields__]
    cols = {f: np.array([getattr(m, f) for m in ms], dtype=float) for f in fields}
    for c in controls:
        block.control(*c)
    for lo, hi in ((0, 7), (7, 131), (131, 300)):  # blocks of any size
        block.add_samples({f: v[lo:hi] for f, v in cols.items()})
    b = block.finish({})
    assert np.ptp(b["yaw"]) < 1.0 and np.ptp(cols["yaw"]) > 6.0  # the yaw crossed +-pi and was continued
    np.testing.assert_array_equal(a.t, b.t)
    for name in a.signals:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    np.testing.assert_array_equal(a.body_pose, b.body_pose)
    np.testing.assert_array_equal(a.wheel_poses, b.wheel_poses)
    with pytest.raises(ValueError, match="precedes the first control"):
        s = Session(header())
        s.control(0.1, 0.0, 15.0, 0.0)
        s.add_samples({f: v[:3] for f, v in cols.items()})


def test_every_sample_passes_the_plausibility_guard(vehicle):
    """A sample inside a block that fails the guard (energy from nowhere, a non-finite state) ends the
    samples before it, with the guard's own message and the sample's time."""
    with VanSim(vehicle, SuspensionSet(), 1e-3, speed=15.0) as sim:
        samples = sim.record_samples(2)
        for _ in range(3):
            sim.set_controls(0.0, 0.0, 300.0, 0.0)
            sim.advance(10)
        assert samples.n == 16
        good, error = sim.take_samples()
        assert error is None and good["t"].size == 16 and np.allclose(np.diff(good["t"]), 0.002)
        for _ in range(2):
            sim.advance(10)
        samples.rows[3, ROW_VEL] = 400.0  # 400 m/s at the fourth sample
        cols, error = sim.take_samples()
        assert cols["t"].size == 3 and isinstance(error, SimulationError)
        assert "implausible at t = 0.038 s" in str(error) and "energy" in str(error)
        sim.advance(10)
        samples.rows[1, ROW_VEL + 1] = float("nan")
        cols, error = sim.take_samples()
        assert cols["t"].size == 1 and "diverged at t = 0.054 s" in str(error)


def test_the_samples_keep_every_row_when_their_block_grows(vehicle):
    with VanSim(vehicle, SuspensionSet(), 1e-3, speed=15.0) as sim:
        samples = sim.record_samples(2)
        capacity = samples.rows.shape[0]
        while samples.n <= capacity:
            sim.set_controls(0.0, 0.0, 300.0, 0.0)
            sim.advance(10)
        cols, error = sim.take_samples()
        assert error is None and samples.n == 0 and samples.rows.shape[0] == 2 * capacity
        np.testing.assert_allclose(cols["t"], 0.002 * np.arange(cols["t"].size), rtol=0, atol=1e-12)
        assert np.all(np.diff(cols["position"][:, 0]) > 0.0)  # rolling forward, no row lost or repeated


def test_the_heightfield_check_is_computed_once_for_the_same_road_speed_and_grid(vehicle):
    from fullcar_bullet.ride import _load_error, heightfield_load_error
    from lumped.excitation import ISO8608Road

    def road():
        return ISO8608Road("C", 120.0, 7, track_width=vehicle.geometry.track_rear)

    _load_error.cache_clear()
    first = heightfield_load_error(road(), 15.0, 0.05, vehicle, 10.0, 100.0, 0.2)
    assert heightfield_load_error(road(), 15.0, 0.05, vehicle, 10.0, 100.0, 0.2) == first  # an equal road
    assert _load_error.cache_info().hits == 1
    faster = heightfield_load_error(road(), 30.0, 0.05, vehicle, 10.0, 100.0, 0.2)
    assert faster != first and _load_error.cache_info().misses == 2
    assert _load_error.__wrapped__(road(), 15.0, 0.05, vehicle.tyre.vertical_stiffness,
                                   vehicle.mass.unsprung_front_corner,
                                   vehicle.front_leg("linear").spring.coefficient, 10.0, 100.0, 0.2) == first
