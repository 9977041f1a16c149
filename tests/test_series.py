"""Full-car test series on the Dask engine (issue 21): 2 sets x 2 manoeuvres x 2 speeds run on a two-worker
local cluster, every run recorded; the table's and the HTML page's pass/fail matrix agree with the runs' own
recorded summaries; a resumed series runs nothing again."""

import math
import re

import pyarrow.parquet as pq
import pytest

from fullcar_bullet.manoeuvres import load_manoeuvre, with_entry_speed
from lumped.errors import DataFileError
from pipeline.mcap_io import read_recording
from pipeline.series import load_series, run_series, series_from_dict, verdict

SERIES = """
schema = "suspopt.series/1"
manoeuvres = ["iso3888_1_dlc", "iso3888_2"]
speeds_kmh = [60.0, 80.0]
[[sets]]
name = "initial"
front = { spring = "linear", damper = "nonlinear" }
rear = { spring = "nonlinear", damper = "nonlinear" }
[[sets]]
name = "all linear"
front = { spring = "linear", damper = "linear" }
rear = { spring = "linear", damper = "linear" }
[criteria]
peak_roll_deg = 3.0
[simulation]
dt = 0.002
shorten = 0.1
"""


@pytest.fixture(scope="module")
def series(tmp_path_factory):
    d = tmp_path_factory.mktemp("series")
    (d / "s.toml").write_text(SERIES)
    cfg = load_series(d / "s.toml")
    doc = run_series(cfg, d / "out", workers=2)
    return cfg, d / "out", doc


def test_series_matrix_matches_the_runs_own_summaries(series):
    cfg, out, doc = series
    assert doc["status"] == "complete" and doc["runs"] == 8 and doc["runs_run"] == 8 and doc["errors"] == 0
    assert doc["engine"].startswith("local Dask cluster of 2")
    rows = pq.read_table(out / "series.parquet").to_pylist()
    assert [(r["set"], r["manoeuvre"], r["speed_kmh"]) for r in rows] == [
        (s, m, v) for s in ("initial", "all linear") for m in ("iso3888_1_dlc", "iso3888_2") for v in (60.0, 80.0)]
    page = (out / "series.html").read_text()
    cells = {int(m.group(2)): m.group(1) for m in re.finditer(r"<td class='(pass|fail|error)'[^>]*data-run='(\d+)'",
                                                              page)}
    assert sorted(cells) == list(range(8))
    limit = math.radians(3.0)
    for r in rows:
        s = read_recording(out / r["mcap"]).summary  # the run's own summary, from its recording
        assert r["manoeuvre_passed"] == s["passed"]
        assert r["cones_hit"] == s["cones_hit"] and r["peak_roll"] == s["peak_roll"]
        assert r["passed"] == (s["passed"] and s["peak_roll"] <= limit)
        assert cells[r["run"]] == ("pass" if r["passed"] else "fail")
        assert s["entry_speed"] == pytest.approx(r["speed_kmh"] / 3.6)  # the series speed replaced the file's
        if not r["passed"]:
            assert r["reasons"]
    # both verdicts occur, so the comparison above could fail either way
    assert {r["passed"] for r in rows} == {True, False} or {r["manoeuvre_passed"] for r in rows} == {True, False}


def test_resumed_series_runs_nothing_again(series, tmp_path):
    cfg, out, doc = series
    before = (out / "series.parquet").read_bytes()
    again = run_series(cfg, out, resume=True, workers=0)
    assert again["runs_reused"] == 8 and again["runs_run"] == 0
    assert (out / "series.parquet").read_bytes() == before


def test_verdict_reasons():
    ok = {"passed": True, "completed": True, "cones_hit": 0, "termination": "course completed", "peak_roll": 0.05}
    assert verdict(ok) == (True, [])
    assert verdict(ok, peak_roll=0.04)[0] is False
    assert verdict({**ok, "passed": False, "cones_hit": 2}) == (False, ["2 cones hit"])
    assert verdict({"passed": False, "tip_up": True, "loss_of_control": True, "peak_roll": 0.1})[1] == \
        ["tip-up", "loss of control"]
    assert verdict({"passed": False, "stable": False, "responsive": True, "peak_roll": 0.1})[1] == \
        ["not stable (FMVSS 126 yaw-rate ratios)"]


def test_entry_speed_override_and_invalid_series():
    fish = with_entry_speed(load_manoeuvre("fishhook"), 40 * 0.44704)
    assert fish["fishhook"]["entry_speeds_mph"] == pytest.approx((40.0,))
    assert with_entry_speed(load_manoeuvre("iso3888_2"), 20.0)["speed"]["entry_kmh"] == pytest.approx(72.0)
    with pytest.raises(DataFileError, match="no entry speed"):
        with_entry_speed(load_manoeuvre("steady_state_circle"), 20.0)
    base = {"schema": "suspopt.series/1", "manoeuvres": ["steady_state_circle"], "speeds_kmh": [50.0],
            "sets": [{"name": "a"}]}
    with pytest.raises(DataFileError, match=r"\[manoeuvres\[0\]\].*no entry speed"):
        series_from_dict(base, "s.toml")
    with pytest.raises(DataFileError, match=r"\[load_states\] unknown load state 'attic'"):
        series_from_dict({**base, "manoeuvres": ["iso3888_2"], "load_states": ["attic"]}, "s.toml")
    with pytest.raises(DataFileError, match=r"\[sets\].*same file"):
        series_from_dict({**base, "manoeuvres": ["iso3888_2"], "sets": [{"name": "a b"}, {"name": "a/b"}]}, "s.toml")


def test_friction_override_reaches_the_tyres_and_the_recording():
    """A slippery road (friction scale 0.3) changes the run and says so in the recording's metadata."""
    from fullcar_bullet import run_manoeuvre
    from lumped.vehicle.suspension_set import SuspensionSet

    runs = {mu: run_manoeuvre("iso3888_2", SuspensionSet("initial"), dt=2e-3, shorten=0.1, friction=mu)
            for mu in (None, 0.3)}
    assert runs[None].header.metadata["friction"] is None and runs[0.3].header.metadata["friction"] == 0.3
    # 0.3 g of grip cannot carry the lane change's lateral acceleration of the dry road
    assert runs[0.3].summary["peak_ay"] < 0.35 * 9.81 < runs[None].summary["peak_ay"]
    with pytest.raises(ValueError, match="friction"):
        run_manoeuvre("iso3888_2", SuspensionSet("initial"), dt=2e-3, shorten=0.1, friction=-1.0)


def test_a_ride_run_hands_back_what_its_recording_gives(tmp_path):
    """A cross-fidelity ride run (``ride`` in the task) returns what compare_ride reads of it
    (pipeline.series.ride_essentials), so the job need not read the recording; that data equals, bit for
    bit, what the recording reads back to, and the comparison made from either is the same."""
    import numpy as np

    from fullcar_bullet.ride_compare import RIDE_SIGNALS, compare_ride
    from lumped.vehicle.suspension_set import SuspensionSet
    from pipeline.series import ride_essentials, run_recorded

    sset = SuspensionSet("initial")
    task = {"manoeuvre": "ride_iso8608", "set": sset.to_dict(), "vehicle": "", "load_state": "half", "dt": 0.001,
            "shorten": 0.1, "seed": None, "mcap": str(tmp_path / "ride.mcap"), "ride": True}
    res = run_recorded(task)
    assert not res["summary"].get("failed")
    given, read = res["ride"], ride_essentials(read_recording(tmp_path / "ride.mcap", signals=RIDE_SIGNALS))
    assert list(given.signals) == list(read.signals) == list(RIDE_SIGNALS)
    assert len(given.t) > 1000 and np.array_equal(given.t, read.t)
    for k in RIDE_SIGNALS:
        assert given[k].dtype == np.float64 and np.array_equal(given[k], read[k]), k
    assert np.array_equal(given.body_pose, read.body_pose)
    assert given.summary == read.summary == res["summary"]
    for f in ("manoeuvre", "suspension", "dt", "sample_dt", "units", "vehicle_box", "wheel_radius", "wheel_width",
              "metadata", "urdf"):
        assert getattr(given.header, f) == getattr(read.header, f), f
    blocks = [compare_ride([sset], None, "ride_iso8608", load_states=["half"], shorten=0.1,
                           records={("initial", "half"): r}) for r in (given, read)]
    assert blocks[0] == blocks[1]
