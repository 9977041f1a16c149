"""Outputs written safely and run folders that tell the truth (issue 16): atomic files, collision-checked
names, up-front output checks, one writer per output, clean or resumed re-runs, stale state after a
kill, workers that die with the job."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from lumped.errors import DataFileError, read_toml
from pipeline.cli import main
from pipeline.job import run_pipeline
from pipeline.outputs import OutputError, OutputLock, atomic_path, file_digest, file_stem, unique_stems

ROOT = Path(__file__).resolve().parents[1]

TINY = """
schema = "suspopt.run/1"
[optimisation]
cases = ["qc_linear_random"]
landscape = false
duration_scale = 0.25
[verification]
manoeuvres = ["iso3888_1_dlc"]
shorten = 0.25
workers = {workers}
[[verification.sets]]
name = "initial"
front = {{ spring = "linear", damper = "nonlinear" }}
rear = {{ spring = "nonlinear", damper = "nonlinear" }}
[[verification.sets]]
name = "{second}"
front = {{ spring = "linear", damper = "linear" }}
rear = {{ spring = "linear", damper = "linear" }}
[outputs]
figures = false
rrd = false
report = false
"""


def _config(tmp_path, workers=1, second="all linear"):
    p = tmp_path / "run.toml"
    p.write_text(TINY.format(workers=workers, second=second))
    return p


def _set_file(tmp_path, name="initial"):
    p = tmp_path / "set.toml"
    p.write_text(f'name = "{name}"\n[front]\nspring = "linear"\ndamper = "linear"\n'
                 '[rear]\nspring = "linear"\ndamper = "linear"\n')
    return p


# ---- names ------------------------------------------------------------------------------------------------

def test_names_that_share_a_file_are_an_error_and_no_name_leaves_its_folder():
    assert file_stem("soft set") == "soft_set" and file_stem("../../etc/passwd") == "______etc_passwd"
    with pytest.raises(OutputError, match="'soft set' and 'soft_set' would be written to the same file"):
        unique_stems(["soft set", "soft_set"], "suspension set")
    with pytest.raises(OutputError, match="same file"):
        unique_stems(["Soft", "soft"], "suspension set")  # case-insensitive file systems
    assert unique_stems(["a", "b", "a"], "x") == {"a": "a", "b": "b"}


def test_a_set_name_collision_stops_the_run_before_anything_is_written(tmp_path, capsys):
    cfg = _config(tmp_path, second="ini tial")
    cfg.write_text(cfg.read_text().replace('name = "initial"', 'name = "ini_tial"'))
    assert main(["run", str(cfg), "--out", str(tmp_path / "out2"), "--quiet"]) == 2
    assert "'ini_tial' and 'ini tial' would be written to the same file" in capsys.readouterr().err
    assert not (tmp_path / "out2").exists()


# ---- atomic files -----------------------------------------------------------------------------------------

def test_an_interrupted_write_never_appears_under_the_final_name(tmp_path):
    target = tmp_path / "result.json"
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text('{"half": ')
            raise RuntimeError("killed mid-write")
    assert not target.exists() and not list(tmp_path.iterdir())
    with atomic_path(target) as tmp:
        tmp.write_text("{}")
    assert target.read_text() == "{}" and [p.name for p in tmp_path.iterdir()] == ["result.json"]


def test_binary_garbage_as_a_config_names_the_file(tmp_path, capsys):
    p = tmp_path / "garbage.toml"
    p.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(DataFileError, match="garbage.toml: not a text file"):
        read_toml(p, "configuration")
    assert main(["run", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "garbage.toml" in err and "Traceback" not in err


# ---- output checks before any work ---------------------------------------------------------------------------

@pytest.mark.parametrize("where, message", [
    ("existing", "exists; use --force"),
    ("input", "is also an input of this command"),
    ("folder", "is a folder"),
    ("under_a_file", "exists and is a file, not a folder"),
    ("not_mcap", "must end in .mcap"),
])
def test_verify_checks_its_output_before_running(tmp_path, capsys, monkeypatch, where, message):
    import fullcar_bullet

    def no_run(*a, **k):
        raise AssertionError("the full-car run started before the output was checked")

    monkeypatch.setattr(fullcar_bullet, "run_manoeuvre", no_run)  # refused before the simulation, not after
    suspension = _set_file(tmp_path)
    out = {"existing": tmp_path / "old.mcap", "input": suspension, "folder": tmp_path,
           "under_a_file": suspension / "x.mcap", "not_mcap": tmp_path / "run.txt"}[where]
    if where == "existing":
        out.write_bytes(b"precious")
    args = ["verify", "--suspension", str(suspension), "--manoeuvre", "iso3888_1_dlc", "--out", str(out)]
    assert main(args + (["--force"] if where == "input" else [])) == 2
    assert message in capsys.readouterr().err
    if where == "existing":
        assert out.read_bytes() == b"precious"
    assert suspension.read_text().startswith('name = "initial"')


def test_run_and_optimise_refuse_an_output_that_is_a_file_or_not_writable(tmp_path, capsys):
    f = tmp_path / "afile"
    f.write_text("x")
    assert main(["run", "--out", str(f), "--quiet"]) == 2
    assert "exists and is a file" in capsys.readouterr().err
    assert main(["optimise", "qc_linear_random", "--out", "/proc/suspopt-out", "--quiet"]) == 2
    assert "cannot create output folder /proc/suspopt-out" in capsys.readouterr().err
    assert f.read_text() == "x"


def test_dt_out_of_range_is_a_clear_error(tmp_path, capsys):
    suspension = _set_file(tmp_path)
    for dt, message in (("0", "must be a positive number"), ("1e-7", "below the smallest step"),
                        ("0.02", "above")):
        args = ["verify", "--suspension", str(suspension), "--manoeuvre", "iso3888_1_dlc", "--dt", dt,
                "--out", str(tmp_path / f"dt{dt}.mcap")]
        assert main(args) == 2
        assert message in capsys.readouterr().err


def test_verify_runs_in_the_load_state_asked_for(tmp_path, capsys):
    suspension = _set_file(tmp_path)
    args = ["verify", "--suspension", str(suspension), "--manoeuvre", "iso3888_1_dlc", "--shorten", "0.2"]
    assert main(args + ["--load-state", "laden", "--out", str(tmp_path / "a.mcap")]) == 2
    err = capsys.readouterr().err
    assert "unknown load state 'laden'" in err and "empty, half, gvw" in err and "Traceback" not in err
    assert main(args + ["--load-state", "gvw", "--out", str(tmp_path / "b.mcap")]) == 0
    assert "load state: gvw (gross vehicle weight" in capsys.readouterr().out


# ---- one writer per output ------------------------------------------------------------------------------------

def test_a_second_writer_is_refused(tmp_path, capsys):
    out = tmp_path / "run.mcap"
    suspension = _set_file(tmp_path)
    with OutputLock.for_file(out, "another suspopt verify"):
        assert main(["verify", "--suspension", str(suspension), "--manoeuvre", "iso3888_1_dlc",
                     "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert "is being written by pid" in err and "another suspopt verify" in err
    folder = tmp_path / "opt"
    folder.mkdir()
    with OutputLock(folder, "suspopt run --out opt"):
        assert main(["optimise", "qc_linear_random", "--out", str(folder), "--quiet"]) == 2
        assert "is being written by" in capsys.readouterr().err
    assert not out.exists() and not list(folder.glob("*.json"))


# ---- run folders: files, clean re-runs, resume, stale state, workers ------------------------------------------

def _numbers(verification):
    return {m: {s: {k: v for k, v in r.items() if k != "wall_time_s"} for s, r in runs.items()}
            for m, runs in verification.items()}


def test_summary_records_every_file_and_a_rerun_starts_clean_or_resumes(tmp_path):
    cfg = _config(tmp_path)
    out = tmp_path / "out"
    doc = run_pipeline(cfg, out, progress=False)
    assert doc["status"] == "complete" and doc["missing"] == []
    assert set(doc["files"]) == {"cases/qc_linear_random/result.json", "verification/iso3888_1_dlc__initial.mcap",
                                 "verification/iso3888_1_dlc__all_linear.mcap"}
    for rel, f in doc["files"].items():
        assert f["sha256"] == file_digest(out / rel) and f["bytes"] == (out / rel).stat().st_size
    mtimes = {rel: (out / rel).stat().st_mtime_ns for rel in doc["files"]}
    # resume: everything is reused, nothing is rewritten, the numbers are the same
    again = run_pipeline(cfg, out, progress=False, resume=True)
    assert sorted(again["reused"]) == sorted(doc["files"])
    assert {rel: (out / rel).stat().st_mtime_ns for rel in doc["files"]} == mtimes
    assert again["verification"] == doc["verification"] and again["sets"] == doc["sets"]
    # a changed output is not reused
    (out / "verification" / "iso3888_1_dlc__initial.mcap").write_bytes(b"tampered")
    third = run_pipeline(cfg, out, progress=False, resume=True)
    assert "verification/iso3888_1_dlc__initial.mcap" not in third["reused"]
    assert _numbers(third["verification"]) == _numbers(doc["verification"])
    # without resume: a clean folder; the earlier run's files (here one of a set no longer configured) are
    # removed first, a file that is not an output of a run is left alone
    stray = out / "verification" / "iso3888_1_dlc__old_set.mcap"
    stray.write_bytes(b"old")
    mine = out / "notes.txt"
    mine.write_text("the user's own file")
    summary = json.loads((out / "summary.json").read_text())
    summary["files"]["verification/iso3888_1_dlc__old_set.mcap"] = {"status": "complete"}
    (out / "summary.json").write_text(json.dumps(summary))
    clean = run_pipeline(cfg, out, progress=False)
    assert clean["reused"] == [] and not stray.exists() and mine.exists()
    assert _numbers(clean["verification"]) == _numbers(doc["verification"])


def _children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(d.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


def test_sigkill_leaves_no_workers_and_the_next_run_reports_the_stale_folder(tmp_path):
    cfg = _config(tmp_path, workers=2)
    # the full fishhook series runs long enough to be killed half way
    cfg.write_text(cfg.read_text().replace('manoeuvres = ["iso3888_1_dlc"]', 'manoeuvres = ["fishhook"]'))
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "pipeline.cli", "run", str(cfg), "--out", str(out), "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=ROOT)
    workers = []
    deadline = time.time() + 240
    try:
        while time.time() < deadline and proc.poll() is None:
            if list((out / "verification").glob("*.partial")) if (out / "verification").is_dir() else []:
                workers = [c for c in _children(proc.pid) if "spawn_main" in Path(f"/proc/{c}/cmdline").read_text()]
                if len(workers) == 2:
                    break
            time.sleep(0.1)
        assert proc.poll() is None and len(workers) == 2, "the verification did not start in time"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
        deadline = time.time() + 15
        while time.time() < deadline and any(_alive(w) for w in workers):
            time.sleep(0.2)
        assert not any(_alive(w) for w in workers), "worker processes survived the killed job"
    finally:
        proc.kill()
        for w in workers:
            if _alive(w):
                os.kill(w, signal.SIGKILL)
    assert json.loads((out / "summary.json").read_text())["status"] == "running"  # what the kill left
    messages = []
    doc = run_pipeline(_config(tmp_path), out, progress=False, notify=messages.append)
    assert any("did not finish: it was killed or crashed" in m and "'running'" in m for m in messages), messages
    assert doc["status"] == "complete" and not list(out.rglob("*.partial"))


def test_a_case_named_with_dots_and_slashes_writes_only_inside_its_folder(tmp_path):
    """A case whose name contains '../' must not write outside the output folder."""
    src = (ROOT / "lumped" / "data" / "cases" / "2_qc_linear_random.toml").read_text()
    case = tmp_path / "evil.toml"
    case.write_text(src.replace('name = "qc_linear_random"', 'name = "../../escaped"')
                       .replace("duration = 20.0", "duration = 4.0").replace("transient_cut = 3.0",
                                                                            "transient_cut = 1.0"))
    out = tmp_path / "a" / "b"
    assert main(["optimise", str(case), "--out", str(out), "--no-landscape", "--quiet"]) == 0
    written = {p.relative_to(tmp_path) for p in tmp_path.rglob("*") if p.is_file()}
    assert all(str(p).startswith("a/b/") or p.name == "evil.toml" for p in written), written
    assert (out / "result.json").is_file() and any(p.name.startswith("______escaped_") for p in out.iterdir())


def test_frozen_parts_of_a_summary_give_the_same_text():
    """A summary rewritten after every step takes its final large parts from their text serialised once:
    the file is json.dumps(doc, indent=2) character for character, at any depth, beside parts that keep
    changing; a part replaced by another object is serialised anew; NaN is refused when a part freezes."""
    from pipeline.outputs import dumps_json, freeze_json

    doc = {"status": "running", "cross_fidelity": {"ride": {"frf": {"f": [0.1 * i for i in range(50)],
                                                                    "name": "vorne \u00e4 \"x\"", "empty": {},
                                                                    "none": [], "n": None, "ok": True}},
                                                   "other": [1, 2.5e-300, -0.0]},
           "files": {}, "deep": {"a": {"b": {"c": [{"x": 1e300}, [], [[]]]}}}}
    frozen = dict([freeze_json(doc, "cross_fidelity", "ride"), freeze_json(doc, "deep", "a"),
                   freeze_json(doc, "status")])
    assert dumps_json(doc, frozen) == json.dumps(doc, indent=2)
    doc["files"]["x.mcap"] = {"bytes": 3}
    doc["status"] = "complete"  # another object at a frozen place: serialised anew
    assert dumps_json(doc, frozen) == json.dumps(doc, indent=2)
    assert '"status": "complete"' in dumps_json(doc, frozen)
    doc["cross_fidelity"]["ride"] = {"replaced": 1}
    assert dumps_json(doc, frozen) == json.dumps(doc, indent=2)
    with pytest.raises(ValueError, match="not JSON compliant"):
        freeze_json({"a": {"b": float("nan")}}, "a")
