"""The ISO 3888 double lane changes on the full car: run record contract, streaming, time-step convergence,
determinism, cone detection (issue 5 credibility: time step, determinism; outputs)."""

import math
import tomllib

import numpy as np
import pytest

from fullcar_bullet import SIGNALS, load_manoeuvre, run_manoeuvre
from fullcar_bullet.driver import ackermann_angles
from fullcar_bullet.manoeuvres import _data_dir, body_outline, iso3888_course, outline_corners
from fullcar_bullet.model import VanGeometry
from fullcar_bullet.run_record import WHEELS
from lumped.errors import DataFileError
from lumped.vehicle.suspension_set import AxleSetting, SuspensionSet


class ListRecorder:
    """A recorder (record.Recorder protocol) that keeps everything it is given."""

    def __init__(self):
        self.header, self.blocks, self.record, self.calls = None, [], None, []

    def begin(self, header):
        self.calls.append("begin")
        self.header = header

    def append(self, block):
        self.calls.append("append")
        self.blocks.append(block)

    def end(self, record):
        self.calls.append("end")
        self.record = record


@pytest.fixture(scope="module")
def dlc(vehicle):
    rec = ListRecorder()
    record = run_manoeuvre("iso3888_1_dlc", SuspensionSet(), vehicle=vehicle, dt=2e-3, recorder=rec, shorten=0.5)
    return record, rec


def test_run_record_has_every_signal_with_its_shape_and_unit(dlc):
    record, _ = dlc
    n = record.t.size
    assert n > 500
    assert np.allclose(np.diff(record.t), record.header.sample_dt)
    assert record.header.sample_dt == pytest.approx(5 * record.header.dt)
    for name, (unit, shape) in SIGNALS.items():
        assert record[name].shape == (n, *shape), name
        assert record.units[name] == unit
        assert np.all(np.isfinite(record[name])), name
    assert record.body_pose.shape == (n, 7) and record.wheel_poses.shape == (n, 4, 7)
    assert len(WHEELS) == 4
    assert record.header.cones.shape == (18, 2) and record.header.path.shape[1] == 2
    assert record.header.metadata["vehicle_data"]["schema"] == "suspopt.vehicle/1"
    for key in ("peak_roll", "rms_roll", "peak_roll_rate", "rms_roll_rate", "peak_ay", "min_Fz", "cones_hit",
                "passed", "completed"):
        assert key in record.summary
    assert record.summary["completed"] is True


def test_signals_are_physically_consistent(dlc, vehicle):
    record, _ = dlc
    s = record.signals
    assert np.max(np.abs(s["speed"] - 80 / 3.6)) < 1.0  # speed held through the course
    # the lane change to the left: first a left turn (ay > 0, roll > 0: right side down, ISO 8855)
    first = int(np.argmax(np.abs(s["ay"]) > 1.0))
    assert s["ay"][first] > 0.0 and s["yaw_rate"][first] > 0.0
    k = int(np.argmax(s["ay"]))
    assert s["roll"][k] > 0.0 and s["ltr"][k] > 0.0  # loads move to the right (outer) wheels
    assert s["Fz"][k, 1] > s["Fz"][k, 0]
    # handwheel = ratio x road-wheel angle (commanded); the actual mean follows within a control period
    assert np.allclose(s["steer_handwheel"] / vehicle.steering.ratio, s["steer_road_wheel"], atol=5e-3)
    assert 2.0 < record.summary["peak_ay"] < 9.0
    assert record.summary["peak_roll"] == pytest.approx(np.max(np.abs(s["roll"][
        (record.t >= record.summary["metrics_window_start"]) & (record.t <= record.summary["metrics_window_end"])])))


def test_recorder_gets_blocks_every_half_second(dlc):
    record, rec = dlc
    assert rec.calls[0] == "begin" and rec.calls[-1] == "end" and rec.calls.count("end") == 1
    assert rec.header is record.header and rec.record is record
    lengths = [b.t[-1] - b.t[0] + record.header.sample_dt for b in rec.blocks[:-1]]
    assert np.allclose(lengths, 0.5)
    assert np.array_equal(np.concatenate([b.t for b in rec.blocks]), record.t)


@pytest.mark.parametrize("state", ["empty", "half", "gvw"])
def test_halving_the_step_changes_peak_roll_by_less_than_2_percent(vehicle, state):
    a = run_manoeuvre("iso3888_1_dlc", SuspensionSet(), vehicle=vehicle, dt=1e-3, shorten=0.5, load_state=state)
    b = run_manoeuvre("iso3888_1_dlc", SuspensionSet(), vehicle=vehicle, dt=5e-4, shorten=0.5, load_state=state)
    change = abs(b.summary["peak_roll"] / a.summary["peak_roll"] - 1.0)
    assert change < 0.02, change
    assert abs(b.summary["rms_roll"] / a.summary["rms_roll"] - 1.0) < 0.02


def test_runs_are_bit_identical(vehicle):
    """Two runs in one process, the first on a new pybullet client, the second on the same client reused
    (fullcar_bullet.world keeps released clients): the same bits."""
    from fullcar_bullet import world

    susp = SuspensionSet("nonlinear", front=AxleSetting(damper="nonlinear"),
                         rear=AxleSetting(spring="nonlinear", damper="nonlinear"))
    world.close_pool()
    a = run_manoeuvre("iso3888_1_dlc", susp, vehicle=vehicle, dt=2e-3, shorten=0.3)
    assert len(world._pool) == 1
    b = run_manoeuvre("iso3888_1_dlc", susp, vehicle=vehicle, dt=2e-3, shorten=0.3)
    assert a.summary == b.summary
    for name in a.signals:
        assert np.array_equal(a[name], b[name]), name
    assert np.array_equal(a.body_pose, b.body_pose)


def test_obstacle_avoidance_course_and_coasting(vehicle):
    r = run_manoeuvre("iso3888_2", SuspensionSet(), vehicle=vehicle, dt=2e-3, shorten=0.5)
    assert r.summary["completed"] and r.header.cones.shape == (18, 2)
    s = r.signals
    inside = r.t >= r.summary["course_entry_time"]
    assert np.all(np.isnan(s["target_speed"][inside]))  # throttle released: no speed target
    assert np.all(np.diff(s["speed"][inside]) < 1e-3)  # coasting: the speed only falls
    assert r.summary["peak_ay"] > 5.0  # the obstacle avoidance is much harsher than ISO 3888-1
    assert r.summary["passed"] == (r.summary["cones_hit"] == 0)


def test_course_layouts_follow_the_vehicle_width():
    b = 1.8
    c1 = iso3888_course("iso3888_1", b, 0.0, 0.3)
    w = [g.y_left - g.y_right for g in c1.gates]
    assert w == pytest.approx([1.1 * b + 0.25, 1.2 * b + 0.25, 1.3 * b + 0.25])
    assert c1.gates[1].y_right - c1.gates[0].y_right == pytest.approx(3.5)
    assert c1.gates[2].y_right == c1.gates[0].y_right and c1.x_end == 125.0
    c2 = iso3888_course("iso3888_2", b, 0.0, 0.3)
    assert [g.y_left - g.y_right for g in c2.gates] == pytest.approx([1.1 * b + 0.25, b + 1.0, 3.0])
    assert c2.gates[1].y_right - c2.gates[0].y_left == pytest.approx(1.0) and c2.x_end == 61.0


def test_iso3888_1_offset_reading_moves_lane_3_as_documented(vehicle, tmp_path):
    b = 1.795
    edge = iso3888_course("iso3888_1", b, 0.0, 0.3)
    chrono = iso3888_course("iso3888_1", b, 0.0, 0.3, offset_reading="chrono")
    # edge to edge: the right-hand cone rows of lanes 1 and 3 are 3.5 m apart; Chrono: lane 3's right edge
    # is 3.5 m from lane 1's centre line, 0.55 b + 0.125 m further left, everything else unchanged
    assert edge.gates[1].y_right - edge.gates[0].y_right == pytest.approx(3.5)
    assert chrono.gates[1].y_right - chrono.gates[0].centre == pytest.approx(3.5)
    assert chrono.gates[1].centre - edge.gates[1].centre == pytest.approx(0.55 * b + 0.125)
    assert [(g.y_right, g.y_left) for i, g in enumerate(chrono.gates) if i != 1] == \
        [(g.y_right, g.y_left) for i, g in enumerate(edge.gates) if i != 1]
    with pytest.raises(ValueError, match="iso3888_1 layout only"):
        iso3888_course("iso3888_2", b, 0.0, 0.3, offset_reading="chrono")
    # the manoeuvre file key selects it, and the run drives the course it describes
    data = tomllib.loads((_data_dir() / "iso3888_1_dlc.toml").read_text())
    assert data["course"]["offset_reading"] == "edge_to_edge"
    data["course"]["offset_reading"] = "chrono"
    r = run_manoeuvre(data, SuspensionSet(), vehicle=vehicle, dt=2e-3, shorten=0.3)
    expected = iso3888_course("iso3888_1", vehicle.geometry.overall_width, r.header.cones[0, 0], 0.3, "chrono")
    assert np.allclose(r.header.cones, expected.cones)
    assert r.summary["completed"] and r.header.metadata["manoeuvre"]["course"]["offset_reading"] == "chrono"
    data["course"]["layout"] = "iso3888_2"
    with pytest.raises(DataFileError, match=r"\[course.offset_reading\] applies to the iso3888_1 layout only"):
        load_manoeuvre(data)


def _tyre_edges(x, y, yaw, vehicle):
    """Outer edges (x, y) [m] of the four tyres' contact patches of a van whose CG is at (x, y) with yaw."""
    geo = VanGeometry.from_vehicle(vehicle)
    g = vehicle.geometry
    pts = []
    for ax, half in ((geo.front.x, 0.5 * g.track_front), (geo.front.x - g.wheelbase, 0.5 * g.track_rear)):
        for side in (1.0, -1.0):
            for dx in (-0.1, 0.1):
                lx, ly = ax + dx, side * (half + 0.5 * vehicle.tyre.width)
                pts.append((x + math.cos(yaw) * lx - math.sin(yaw) * ly, y + math.sin(yaw) * lx + math.cos(yaw) * ly))
    return np.array(pts)


def _inside(course, pts):
    return all(g.y_right <= py <= g.y_left for px, py in pts for g in course.gates if g.x0 <= px <= g.x1)


def test_the_body_outline_hits_cones_the_tyres_would_miss(vehicle):
    """A path that keeps every tyre inside the lanes but lets the body cross a boundary counts as a hit:
    the 1.795 m body is wider than the tyres' outer edges."""
    g = vehicle.geometry
    outline = body_outline(VanGeometry.from_vehicle(vehicle).front.x, g.wheelbase, g.overall_length,
                           g.overall_width)
    assert outline[0] - outline[1] == pytest.approx(g.overall_length) and outline[2] == 0.5 * g.overall_width
    course = iso3888_course("iso3888_1", g.overall_width, 10.0, 0.3)
    lane1 = course.gates[0]
    tyre_half = 0.5 * max(g.track_front, g.track_rear) + 0.5 * vehicle.tyre.width
    y = lane1.y_left - 0.5 * (tyre_half + outline[2])  # between the tyre edge and the body side
    hits = set()
    for x in np.arange(5.0, 30.0, 0.2):  # drives straight along the left side of lane 1
        assert _inside(course, _tyre_edges(x, y, 0.0, vehicle))
        hits |= course.outline_hits(outline_corners(x, y, 0.0, outline))
    assert hits == set(lane1.cones_left)  # every left cone of lane 1, nothing on the right
    # centred in the lane the body clears both sides; yawed by 8 deg the overhangs swing out over both
    # boundaries (front left, rear right) while the tyres stay inside: the outline turns with the body
    centre = lane1.centre
    assert course.outline_hits(outline_corners(20.0, centre, 0.0, outline)) == set()
    yaw = math.radians(8.0)
    assert _inside(course, _tyre_edges(20.0, centre, yaw, vehicle))
    yawed = course.outline_hits(outline_corners(20.0, centre, yaw, outline))
    assert yawed & set(lane1.cones_left) and yawed & set(lane1.cones_right)


def test_outline_edges_are_clipped_to_the_lanes():
    c = iso3888_course("iso3888_1", 1.8, 0.0, 0.3)
    g = c.gates[0]
    # corners before and after lane 1, the long side above its left boundary inside it: all three cones
    box = [(-1.0, g.y_left + 0.1), (16.0, g.y_left + 0.1), (16.0, g.y_left - 0.5), (-1.0, g.y_left - 0.5)]
    assert c.outline_hits(box) == set(g.cones_left)
    # a side crossing the right boundary only in the last few metres of lane 1: only the cone owning them
    tilted = [(10.0, g.y_right + 0.2), (16.0, g.y_right - 0.1), (16.0, g.y_right + 0.5), (10.0, g.y_right + 0.8)]
    assert c.outline_hits(tilted) == {g.cones_right[2]}
    # between the gates nothing counts, inside the lane nothing counts
    assert c.outline_hits([(20.0, 9.0), (30.0, 9.0), (30.0, 8.0), (20.0, 8.0)]) == set()
    assert c.outline_hits([(2.0, -0.5), (6.0, -0.5), (6.0, 0.5), (2.0, 0.5)]) == set()


def test_ackermann_steers_the_inner_wheel_more():
    left, right = ackermann_angles(0.1, 2.664, 1.5, 1.0)
    assert left > 0.1 > right
    assert math.tan(left) == pytest.approx(2.664 / (2.664 / math.tan(0.1) - 0.75))
    assert ackermann_angles(0.1, 2.664, 1.5, 0.0) == (0.1, 0.1)
    l2, r2 = ackermann_angles(-0.1, 2.664, 1.5, 1.0)
    assert (l2, r2) == pytest.approx((-right, -left))
