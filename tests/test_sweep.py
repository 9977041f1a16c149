"""Design sweeps on the Dask engine (issue 21): the same bits on a two-worker local cluster as in one process,
a killed sweep resumes with only its missing batches, an unreachable scheduler and an invalid sweep file are
clear errors before any work."""

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from test_outputs import _alive

from lumped.errors import DataFileError
from pipeline.cli import main
from pipeline.engine import Engine, EngineError
from pipeline.outputs import file_digest
from pipeline.sweep import MAX_POINTS, load_sweep, run_sweep, sweep_from_dict

ROOT = Path(__file__).resolve().parents[1]

TINY = """
schema = "suspopt.sweep/1"
case = "qc_nonlinear_damper"
[design]
sampling = "grid"
grid_points = {n}
[operating_points]
speeds_kmh = [40.0, 60.0]
[simulation]
duration_s = {duration}
transient_cut_s = 0.5
[engine]
batch_size = 4
"""


def _file(tmp_path, n=4, duration=2.0, name="sweep.toml"):
    p = tmp_path / name
    p.write_text(TINY.format(n=n, duration=duration))
    return p


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    """The tiny sweep run in this process (no cluster): the reference table."""
    d = tmp_path_factory.mktemp("serial")
    doc = run_sweep(load_sweep(_file(d)), d / "out", workers=0)
    return d / "out", doc


def test_two_worker_cluster_gives_the_same_bits_as_one_process(serial, tmp_path):
    ref, ref_doc = serial
    doc = run_sweep(load_sweep(_file(tmp_path)), tmp_path / "out", workers=2)
    assert doc["status"] == ref_doc["status"] == "complete"
    assert doc["engine"].startswith("local Dask cluster of 2") and doc["scheduling"]["workers_used"] == 2
    assert doc["batches"] == 8 and doc["points"] == 32
    a, b = pq.read_table(ref / "sweep.parquet"), pq.read_table(tmp_path / "out" / "sweep.parquet")
    assert a.equals(b)
    assert file_digest(ref / "sweep.parquet") == file_digest(tmp_path / "out" / "sweep.parquet")
    t = a.to_pydict()
    assert t["point"] == list(range(32)) and set(t["status"]) == {"ok"}
    # the table means something: a stiffer damper changes comfort, the second speed is the faster one
    assert np.all(np.isfinite(t["objective"])) and len(set(np.round(t["a_w"], 9))) > 10
    assert t["speed"][0] == pytest.approx(40 / 3.6) and t["speed"][-1] == pytest.approx(60 / 3.6)
    for f in ("figures/sweep_objective.png", "figures/sweep_tradeoff.png"):
        assert (tmp_path / "out" / f).stat().st_size > 10_000


def test_killed_sweep_resumes_with_only_the_missing_batches(serial, tmp_path):
    """SIGKILL a sweep on a two-worker cluster after its first batches: its workers die with it, and a
    resumed run does only the batches the manifest does not hold, giving the same table as an uninterrupted
    run (of a longer sweep: 32 batches)."""
    cfg = _file(tmp_path, n=8, duration=4.0)
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "pipeline.cli", "sweep", str(cfg), "--out", str(out), "--quiet",
                             "--workers", "2"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=ROOT)
    manifest, workers = {}, []
    deadline = time.time() + 180
    try:
        while time.time() < deadline and proc.poll() is None:
            try:
                manifest = json.loads((out / "manifest.json").read_text())
            except (OSError, json.JSONDecodeError):
                manifest = {}
            if len(manifest.get("parts", {})) >= 2:
                os.kill(proc.pid, signal.SIGKILL)
                break
            time.sleep(0.01)
        proc.wait(timeout=10)
        assert proc.returncode == -signal.SIGKILL, f"the sweep was not killed in time: {proc.stderr.read()[-500:]}"
        workers = manifest["workers"]
        assert len(workers) == 2
        deadline = time.time() + 15
        while time.time() < deadline and any(_alive(w) for w in workers):
            time.sleep(0.2)
        assert not any(_alive(w) for w in workers), "worker processes survived the killed sweep"
    finally:
        proc.kill()
        for w in workers:
            if _alive(w):
                os.kill(w, signal.SIGKILL)
    left = json.loads((out / "manifest.json").read_text())
    finished = {int(b) for b, e in left["parts"].items() if e["status"] == "complete"}
    assert 2 <= len(finished) < left["batches"] == 32
    assert not (out / "sweep.parquet").exists()
    stamps = {b: (out / f"parts/part-{b:06d}.parquet").stat().st_mtime_ns for b in finished}
    messages = []
    doc = run_sweep(load_sweep(cfg), out, resume=True, workers=0, notify=messages.append)
    assert any("did not finish: it was killed or crashed" in m for m in messages), messages
    assert doc["batches_reused"] == len(finished) and doc["batches_run"] == 32 - len(finished)
    assert all((out / f"parts/part-{b:06d}.parquet").stat().st_mtime_ns == s for b, s in stamps.items())
    whole = run_sweep(load_sweep(cfg), tmp_path / "whole", workers=0)
    assert whole["batches_run"] == 32
    assert file_digest(out / "sweep.parquet") == file_digest(tmp_path / "whole" / "sweep.parquet")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_unreachable_scheduler_is_a_clear_error_within_seconds(tmp_path, capsys):
    address = f"tcp://127.0.0.1:{_free_port()}"
    t0 = time.perf_counter()
    with pytest.raises(EngineError, match="cannot reach the Dask scheduler at " + address):
        Engine(scheduler=address, connect_timeout=1.0).start()
    assert time.perf_counter() - t0 < 5.0
    t0 = time.perf_counter()
    assert main(["sweep", str(_file(tmp_path)), "--out", str(tmp_path / "out"), "--scheduler", address]) == 2
    assert time.perf_counter() - t0 < 15.0
    err = capsys.readouterr().err
    assert "suspopt: error: cannot reach the Dask scheduler" in err and "dask scheduler" in err
    assert "Traceback" not in err


@pytest.mark.parametrize("change, key, message", [
    ({"design": {"variables": {"stiffness": {"lower": 0.5, "upper": 2.0}}}}, "design.variables.stiffness",
     "unknown design variable"),
    ({"design": {"variables": {"damper": {"lower": 2.0, "upper": 2.0}}}}, "design.variables.damper", "empty range"),
    ({"design": {"variables": {"damper": {"lower": 0.5, "upper": 2.0, "points": 1}}}}, "design.variables.damper.points",
     None),
    ({"design": {"sampling": "sobol"}}, "design.samples", "needs the number of designs"),
    ({"design": {"grid_points": 3200}}, "design", "use --force"),
    ({"operating_points": {"load_states": ["overloaded"]}}, "operating_points.load_states", "unknown load state"),
    ({"operating_points": {"speeds_kmh": []}, "case": "qc_linear_chirp"}, None, None),
    ({"operating_points": {"speeds_kmh": [50.0]}, "case": "qc_linear_chirp"}, "operating_points", "random road"),
    ({"operating_points": {"road_classes": ["Z"]}}, "operating_points.road_classes[0]", "must be one of"),
])
def test_invalid_sweep_file_is_rejected(change, key, message):
    base = {"schema": "suspopt.sweep/1", "case": "qc_nonlinear_damper", "design": {"grid_points": 4},
            "operating_points": {"speeds_kmh": [40.0, 60.0]}}
    d = {**base, **{k: {**base.get(k, {}), **v} if isinstance(v, dict) else v for k, v in change.items()}}
    if key is None:  # a valid variation: the case's own speed for a chirp road
        assert sweep_from_dict(d).n_points == 16
        return
    with pytest.raises(DataFileError) as e:
        sweep_from_dict(d, "x.toml")
    assert f"[{key}]" in str(e.value) and (message is None or message in str(e.value))


def test_invalid_sweep_file_on_the_command_line_is_one_line_and_writes_nothing(tmp_path, capsys):
    cfg = _file(tmp_path)
    cfg.write_text(cfg.read_text().replace("grid_points = 4", "grid_points = 4\n[design.variables.stiffness]\n"
                                           "lower = 0.5\nupper = 2.0"))
    assert main(["sweep", str(cfg), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("suspopt: error: ") and "[design.variables.stiffness] unknown design variable" in err
    assert not (tmp_path / "out").exists()


def test_more_than_ten_million_points_run_only_with_force():
    d = {"schema": "suspopt.sweep/1", "case": "qc_nonlinear_damper", "design": {"grid_points": 3163}}
    assert 3163 ** 2 > MAX_POINTS
    assert sweep_from_dict(d, force=True).n_points == 3163 ** 2


def test_a_task_error_is_a_failure_in_its_place_and_main_functions_are_refused():
    from lumped.study.cases import load_case
    from pipeline.engine import TaskFailure

    seen, progress = [], []
    with Engine(workers=0) as engine:
        out = engine.map(load_case, ["qc_linear_random", "no_such_case", "hc_linear"],
                         on_result=lambda i, r: seen.append(i), progress=lambda d, t, eta: progress.append((d, t)))
        assert [type(r).__name__ for r in out] == ["Case", "TaskFailure", "Case"]
        assert isinstance(out[1], TaskFailure) and out[1].index == 1 and out[1].error == "DataFileError"
        assert "unknown case 'no_such_case'" in out[1].message
        assert seen == [0, 1, 2] and progress[-1] == (3.0, 3.0)

        def here(x):
            return x

        here.__module__ = "__main__"
        with pytest.raises(EngineError, match="defined in __main__"):
            engine.map(here, [1])


def test_the_load_state_axis_runs_the_van_in_each_state(tmp_path):
    """Operating points over load states: the same designs empty and at GVW give different ride metrics, and
    the GVW rows match a sweep of the GVW state alone."""
    both = tmp_path / "both.toml"
    both.write_text(TINY.format(n=2, duration=2.0).replace("speeds_kmh = [40.0, 60.0]",
                                                            'speeds_kmh = [50.0]\nload_states = ["empty", "gvw"]'))
    one = tmp_path / "gvw.toml"
    one.write_text(TINY.format(n=2, duration=2.0).replace("speeds_kmh = [40.0, 60.0]",
                                                           'speeds_kmh = [50.0]\nload_states = ["gvw"]'))
    run_sweep(load_sweep(both), tmp_path / "both", workers=0)
    run_sweep(load_sweep(one), tmp_path / "gvw", workers=0)
    t = pq.read_table(tmp_path / "both" / "sweep.parquet").to_pydict()
    g = pq.read_table(tmp_path / "gvw" / "sweep.parquet").to_pydict()
    assert set(t["load_state"]) == {"empty", "gvw"}
    empty = [a for a, ls in zip(t["a_w"], t["load_state"]) if ls == "empty"]
    laden = [a for a, ls in zip(t["a_w"], t["load_state"]) if ls == "gvw"]
    assert len(empty) == len(laden) == 4
    assert all(abs(e / f - 1.0) > 0.01 for e, f in zip(empty, laden))  # a heavier body rides differently
    assert laden == g["a_w"]


def test_tasks_come_in_whole_rounds_of_the_workers():
    """Auto-sized tasks: about task_seconds each, and a count that is a multiple of the workers (the last round
    keeps every worker busy); each point's designs are cut into batches whose sizes differ by one at most; a
    batch_size asked for is a ceiling."""
    from pipeline.sweep import _batches, batches_per_point

    # 10^4 designs of 2.1 ms: 21 tasks of a second; on 2 workers 22, on 3 workers 21, on 4 workers 24
    assert [batches_per_point(10_000, 1, w, 0, 2.1e-3, 1.0) for w in (1, 2, 3, 4)] == [21, 22, 21, 24]
    assert batches_per_point(1000, 3, 2, 0, 2e-3, 1.0) == 2  # 3 points x 2 = 6 tasks of 0.67 s
    assert batches_per_point(3, 1, 4, 0, 1.0, 1.0) == 3  # never more batches than designs
    assert batches_per_point(10, 1, 2, 0, 1e-6, 1.0) == 2  # a short sweep still uses both workers
    assert batches_per_point(64, 2, 2, 4) == 16  # batch_size: the fewest batches of at most that many
    cfg = sweep_from_dict({"schema": "suspopt.sweep/1", "case": "qc_nonlinear_damper",
                           "design": {"grid_points": 10}, "operating_points": {"speeds_kmh": [40.0, 60.0]}}, "t")
    b = _batches(cfg, 7)
    sizes = [b1 - b0 for _, b0, b1 in b]
    assert len(b) == 14 and max(sizes) - min(sizes) <= 1 and sum(sizes) == 200
    assert [o for o, _, _ in b] == [0] * 7 + [1] * 7 and b[0][1] == 0 and b[6][2] == 100
    assert all(b[i][2] == b[i + 1][1] for i in range(6))
