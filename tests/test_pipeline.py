"""``suspopt run``: a shortened default job writes every output, is reproducible, survives Ctrl-C, and
rejects a bad configuration before any work."""

import json
import math
import shutil
import signal
import subprocess
import sys
import time
from html.parser import HTMLParser
from importlib import resources

import jsonschema
import pytest
from browser import check_page, chromium

from lumped.errors import DataFileError
from pipeline.cli import main
from pipeline.config import load_config
from pipeline.job import run_pipeline

pytestmark = pytest.mark.slow  # end-to-end: minutes on the 2-core machine (-m "not slow" skips them)

QUICK = """
schema = "suspopt.run/1"
[optimisation]
cases = ["qc_linear_random", "qc_nonlinear_damper", "hc_linear", "hc_nonlinear", "hc_roll"]
landscape = true
landscape_n = 5
duration_scale = 0.3
[verification]
manoeuvres = ["iso3888_1_dlc"]
shorten = 0.25
workers = 2
[[verification.sets]]
name = "initial"
front = { spring = "linear", damper = "nonlinear" }
rear = { spring = "nonlinear", damper = "nonlinear" }
[[verification.sets]]
name = "linear optimum"
front_case = "qc_linear_random"
rear_case = "hc_linear"
[[verification.sets]]
name = "nonlinear optimum"
front_case = "qc_nonlinear_damper"
rear_case = "hc_roll"
"""


def _write(tmp_path, text, name="run.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.fixture(scope="module")
def quick_job(tmp_path_factory):
    """The quick job (two workers, early start) and its schedule (run_pipeline's timeline)."""
    d = tmp_path_factory.mktemp("run")
    cfg = _write(d, QUICK)
    events = []
    doc = run_pipeline(cfg, d / "out", progress=False, timeline=events)
    return d / "out", doc, cfg, events


@pytest.fixture(scope="module")
def quick_run(quick_job):
    return quick_job[:3]


class _Refs(HTMLParser):
    def __init__(self):
        super().__init__()
        self.refs = []

    def handle_starttag(self, tag, attrs):
        for k, v in attrs:
            if k in ("href", "src") and v is not None:
                self.refs.append(v)


def test_quick_run_writes_every_output(quick_run):
    out, doc, _ = quick_run
    assert doc["status"] == "complete" and doc["missing"] == []
    schema = json.loads((resources.files("pipeline") / "data" / "summary.schema.json").read_text())
    on_disk = json.loads((out / "summary.json").read_text())
    jsonschema.validate(on_disk, schema)
    # in the configured order, whatever order they ran in
    assert list(on_disk["cases"]) == ["qc_linear_random", "qc_nonlinear_damper", "hc_linear", "hc_nonlinear", "hc_roll"]
    assert set(on_disk["verification"]["iso3888_1_dlc"]) == {"initial", "linear optimum", "nonlinear optimum"}
    # the full car ran in the verification's load state (empty by default), the cases in the design state
    assert (on_disk["vehicle"]["load_state"], on_disk["vehicle"]["design_load_state"]) == ("empty", "half")
    for rel in on_disk["outputs"]["figures"] + on_disk["outputs"]["rrd"] + on_disk["outputs"]["mcap"]:
        assert (out / rel).is_file() and (out / rel).stat().st_size > 0, rel
    assert any(f.startswith("verification/") for f in on_disk["outputs"]["figures"])
    assert any(f.endswith(".png") for f in on_disk["outputs"]["figures"])
    for c in on_disk["cases"].values():
        json.loads((out / c["result_file"]).read_text())
    # the report references only files that exist (figures are embedded)
    parser = _Refs()
    parser.feed((out / "report.html").read_text())
    assert parser.refs, "the report links to its files"
    for ref in parser.refs:
        if ref.startswith(("data:", "#")):  # embedded figures; links inside the page (the browser test)
            continue
        assert (out / ref).exists(), ref
    assert sum(r.startswith("data:image/png") for r in parser.refs) >= 5


def _rrd_colours(rrd) -> dict[str, str]:
    """label -> CSS rgb() of each run's roll series in a replay .rrd (what the rerun viewer draws)."""
    from rerun.chunk import RrdReader

    out = {}
    for chunk in RrdReader(rrd).stream():
        if chunk.is_static and chunk.entity_path.startswith("/plots/roll/"):
            batch = chunk.to_record_batch()
            names = {n.rsplit(":", 1)[1]: n for n in batch.schema.names if "SeriesLines:" in n}
            label = batch.column(names["names"]).to_pylist()[0][0]
            rgba = int(batch.column(names["colors"]).to_pylist()[0][0])
            out[label] = f"rgb({rgba >> 24 & 255}, {rgba >> 16 & 255}, {rgba >> 8 & 255})"
    return out


def test_report_in_a_real_browser(quick_run, tmp_path):
    """Chromium renders the report: the decision comes first with one row per set, every image loads, every
    link inside the page has its target, the page is a fraction of the old 31,000 px, and each set's swatch
    has the colour rerun draws that set's series with."""
    if chromium() is None:
        pytest.skip("no Chromium on this machine (.ci/run installs Debian's chromium package)")
    out, doc, _ = quick_run
    seen = check_page(out / "report.html", screenshot=tmp_path / "report.png")
    assert seen["title"].startswith("suspopt report")
    assert seen["first_section"] == "decision"
    assert seen["decision_rows"] == ["initial", "linear optimum", "nonlinear optimum"]
    assert "load state" in seen["decision_text"]
    assert seen["images"] >= 5 and seen["broken_images"] == []
    assert seen["links"] >= 8 and seen["dead_links"] == []
    assert 1000 < seen["height"] < 15000
    assert (tmp_path / "report.png").stat().st_size > 10_000
    rerun = _rrd_colours(out / "verification" / "iso3888_1_dlc.rrd")
    assert set(rerun) == set(seen["swatches"]) == {"initial", "linear optimum", "nonlinear optimum"}
    assert seen["swatches"] == rerun
    assert len(set(rerun.values())) == 3
    # and the check itself sees a broken page as broken
    bad = tmp_path / "bad.html"
    bad.write_text("<html><body><img alt='x' src='data:image/png;base64,AAAA'><a href='#nowhere'>x</a></body></html>")
    seen = check_page(bad)
    assert seen["broken_images"] == ["x"] and seen["dead_links"] == ["#nowhere"] and seen["decision_rows"] is None


def _difference(a, b, path: str = "") -> str | None:
    """Path of the first difference between two JSON documents, exact to the last bit (None: none)."""
    if isinstance(a, dict) and isinstance(b, dict):
        if a.keys() != b.keys():
            return f"{path}: keys {sorted(a)} != {sorted(b)}"
        return next((d for k in a if (d := _difference(a[k], b[k], f"{path}/{k}"))), None)
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return f"{path}: lengths {len(a)} != {len(b)}"
        return next((d for i, (x, y) in enumerate(zip(a, b)) if (d := _difference(x, y, f"{path}[{i}]"))), None)
    return None if a == b else f"{path}: {a!r} != {b!r}"


def _part_of_quick(cases: list[str], sets: list[str], outputs: str = "", ride: bool = False) -> str:
    """QUICK with only some of its cases and sets (everything else as in QUICK), the cross-fidelity ride
    (``ride``) and an [outputs] table."""
    head, *blocks = QUICK.split("[[verification.sets]]\n")
    kept = [b for b in blocks if b.split('"')[1] in sets]
    assert len(kept) == len(sets), sets
    head = head.replace(head[head.index("cases = "):head.index("\n", head.index("cases = "))],
                        "cases = [" + ", ".join(f'"{c}"' for c in cases) + "]")
    if ride:
        head = head.replace("workers = 2\n", 'workers = 2\nride = ["ride_iso8608"]\n')
    return head + "".join("[[verification.sets]]\n" + b for b in kept) + (f"[outputs]\n{outputs}\n" if outputs else "")


# The two parts of the quick job that the tests below run again (so that it is not made twice in full),
# each with the cross-fidelity ride added (every set in every load state: 6 runs): on a fresh
# two-worker cluster without figures, and in this process with its stages one after the other.
ENGINE_PART = (["qc_nonlinear_damper", "hc_nonlinear", "hc_roll"], ["initial", "nonlinear optimum"])
SERIAL_PART = (["qc_linear_random", "hc_linear"], ["initial", "linear optimum"])


@pytest.fixture(scope="module")
def engine_part(tmp_path_factory):
    d = tmp_path_factory.mktemp("engine_part")
    cfg = _write(d, _part_of_quick(*ENGINE_PART, outputs="figures = false", ride=True))
    return d / "out", run_pipeline(cfg, d / "out", progress=False), cfg


@pytest.fixture(scope="module")
def serial_part(tmp_path_factory):
    d = tmp_path_factory.mktemp("serial_part")
    cfg = _write(d, _part_of_quick(*SERIAL_PART, ride=True).replace("workers = 2", "workers = 1"))
    return d / "out", run_pipeline(cfg, d / "out", progress=False, early_start=False), cfg


def _as_part(whole: dict, part: dict, cases: list[str], sets: list[str]) -> dict:
    """The entries of the whole job's numbers ``whole`` that a job of some of its ``cases`` and ``sets`` gives
    (``part``: that job's numbers, which must hold exactly those cases and sets)."""
    assert list(part["cases"]) == cases and list(part["sets"]) == sets
    assert {m: list(r) for m, r in part["verification"].items()} == {"iso3888_1_dlc": sets}
    assert part["comparison"]["iso3888_1_dlc"], "a comparison of the two sets"
    return {"cases": {c: whole["cases"][c] for c in cases}, "sets": {s: whole["sets"][s] for s in sets},
            "verification": {m: {s: whole["verification"][m][s] for s in r} for m, r in part["verification"].items()},
            "comparison": {m: {k: whole["comparison"][m][k] for k in c} for m, c in part["comparison"].items()},
            # the findings are sentences made from the numbers above: those of the part, in their order
            "findings": [f for f in whole["findings"] if f in part["findings"]]}


def test_rerun_gives_identical_numbers(quick_run, engine_part):
    """Every number of summary.json is the same to the last bit on a re-run, apart from wall times and
    output paths. The full-car runs happen in fresh worker processes, so this also checks that nothing
    depends on a process's memory layout (LAPACK-based fits did: see lumped.signals.lstsq_exact).

    The re-run is a part of the quick job (ENGINE_PART): a quarter-car and two half-car cases with their
    landscapes (the second half-car case starts from the first's optimum), the fixed set run beside the
    cases (early start) and a set from the cases' optima, both in the lane change on a fresh two-worker
    cluster, the comparison of the two sets, the findings, the replay and the report. Each of its numbers
    must equal the quick job's, which also checks that a run does not depend on the other runs of its job.
    Figures are drawn from these numbers and not part of them; the serial part draws them in both
    schedules. Its cross-fidelity ride runs, made in the same fresh workers, are checked against runs in
    this process by test_ride_runs_on_the_engine_equal_the_comparison_in_process."""
    _, doc, _ = quick_run
    out2, doc2, _ = engine_part
    cases, sets = ENGINE_PART
    b = _numbers(doc2)
    a = _as_part(_numbers(doc), b, cases, sets)
    for c in cases:  # the figures' file names (the part draws none)
        a["cases"][c] = {k: v for k, v in a["cases"][c].items() if k != "figures"}
        assert b["cases"][c].pop("figures") == []
    assert b["findings"], "the part has findings (the nonlinear optimum against the initial set; case 6)"
    for key in ("cases", "sets", "verification", "comparison", "findings"):
        diff = _difference(a[key], b[key], key)
        assert diff is None, diff
    assert (out2 / "report.html").is_file() and doc2["outputs"]["rrd"]


def test_the_schedule_runs_each_set_as_soon_as_its_cases_are_done(quick_job):
    """With early start the cases run in the order the sets need them (the linear optimum's two cases
    first, then the nonlinear optimum's, hc_nonlinear before hc_roll, which starts from it), each set's
    full-car runs are submitted as soon as its cases are done, and every case's figures are drawn off the
    main process's chain of cases: by an engine worker after the case (while the cases run only when no
    run waits or runs, one figure task at a time), or by the main process once the cases are done (a
    figure task no worker had started), listed in result.json and the summary once written."""
    out, doc, _, events = quick_job
    main = [e for e in events if e["where"] == "main"]
    cases = [e for e in main if e["what"].startswith("case ")]
    order = [e["what"][5:] for e in cases]
    if any(e["what"] == "wait for the half car's kernels" for e in main):
        # a cold cache: the quarter-car cases ran while the half car's kernels compiled
        assert order == ["qc_linear_random", "qc_nonlinear_damper", "hc_linear", "hc_nonlinear", "hc_roll"]
    else:
        assert order == ["qc_linear_random", "hc_linear", "qc_nonlinear_damper", "hc_nonlinear", "hc_roll"]
    at = {e["what"][5:]: e for e in cases}
    submits = {e["what"].removeprefix("submit the runs of "): e["start"] for e in main
               if e["what"].startswith("submit ")}
    assert list(submits) == ["'initial'", "'linear optimum'", "'nonlinear optimum'"]
    assert submits["'initial'"] <= at["qc_linear_random"]["start"]
    for name, needs in (("'linear optimum'", ("qc_linear_random", "hc_linear")),
                        ("'nonlinear optimum'", ("qc_nonlinear_damper", "hc_roll"))):
        done = max(at[c]["end"] for c in needs)
        later = [e["start"] for e in cases if e["start"] >= done]
        assert done <= submits[name] <= min(later, default=math.inf), (name, submits, at)
    runs = [e for e in events if e["what"].startswith("run ")]
    assert len(runs) == 3 and all(e["where"].startswith("worker ") for e in runs)
    drawn = {e["what"][8:]: e for e in events if e["what"].startswith("figures ")}
    assert set(drawn) == set(at)
    # while the cases ran, a worker took a figure task only when no run waited or ran, one at a time
    early = [e for e in drawn.values() if e["start"] < cases[-1]["end"]]
    for e in early:
        assert not [r for r in runs if r["start"] + 0.05 < e["start"] < r["end"] - 0.05], (e, runs)
        assert not [f for f in early if f is not e and f["start"] <= e["start"] < f["end"] - 0.05], (e, early)
    for name, e in drawn.items():
        assert e["start"] >= at[name]["end"], (name, e)
        assert e["where"].startswith("worker ") or e["start"] >= cases[-1]["end"], (name, e)
        listed = json.loads((out / doc["cases"][name]["result_file"]).read_text())["figures"]
        assert len(listed) == 5 and [f"cases/{name}/{f}" for f in listed] == doc["cases"][name]["figures"]
        assert all((out / "cases" / name / f).is_file() for f in listed)
    # the summary lists the case figures in the configured order of the cases, then the others
    case_figures = [f for f in doc["outputs"]["figures"] if f.startswith("cases/")]
    assert case_figures == [f for c in doc["cases"].values() for f in c["figures"]]
    assert doc["outputs"]["figures"][:len(case_figures)] == case_figures


def test_figures_drawn_off_the_chain_are_the_ones_drawn_in_place(quick_job, serial_part):
    """The quick job drew its case figures after the cases (on a worker from the case and the vehicle,
    the problem rebuilt and the responses simulated again, or in the main process when no worker had
    started them); the serial part drew those of two of its cases in place, right after the search: the
    same PNG files, byte for byte, but for the landscape figure, which prints the landscape's wall time.
    (tests/test_schedule.py compares all five of a worker's with this process's, from the same result.)"""
    out, doc, _, events = quick_job
    out2, doc2, _ = serial_part
    for name in SERIAL_PART[0]:
        files = doc["cases"][name]["figures"]
        assert files == doc2["cases"][name]["figures"] and len(files) == 5
        for f in files:
            if not f.endswith("_landscape.png"):
                assert (out / f).read_bytes() == (out2 / f).read_bytes(), f


def test_interrupted_run_leaves_readable_outputs(tmp_path):
    cfg = _write(tmp_path, QUICK.replace('landscape_n = 5', 'landscape_n = 30').replace("duration_scale = 0.3",
                                                                                        "duration_scale = 0.6"))
    out = tmp_path / "out"
    # the child gets the default SIGINT disposition even when the tests themselves run as a background job
    # (a shell starts those with SIGINT ignored, and a child would inherit that)
    proc = subprocess.Popen([sys.executable, "-m", "pipeline.cli", "run", str(cfg), "--out", str(out), "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    summary = out / "summary.json"
    deadline = time.time() + 120
    while time.time() < deadline:  # wait until the first case is in the summary
        if summary.exists():
            try:
                if json.loads(summary.read_text())["cases"]:
                    break
            except (json.JSONDecodeError, KeyError):
                pass
        if proc.poll() is not None:
            pytest.fail(f"the run ended before it could be interrupted: {proc.stderr.read()}")
        time.sleep(0.05)
    seen = json.loads(summary.read_text())
    assert proc.poll() is None, "the run ended before it could be interrupted"
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, (err, list(seen["cases"]), json.loads(summary.read_text())["status"])
    assert "interrupted" in err
    doc = json.loads(summary.read_text())
    assert doc["status"] == "interrupted" and doc["missing"], doc
    assert "report.html" in doc["missing"]
    from pipeline.plots import case_figure_stems

    for name, c in doc["cases"].items():  # what was written is complete and readable
        listed = json.loads((out / c["result_file"]).read_text())["figures"]
        assert all((out / "cases" / name / f).is_file() for f in listed)
        # a figure not written (still to draw on a worker) is in 'missing'
        unlisted = {f"cases/{name}/{stem}.png" for stem in case_figure_stems(name, True).values()} \
            - {f"cases/{name}/{f}" for f in listed}
        assert unlisted <= set(doc["missing"]), (name, listed, doc["missing"])
    assert not list(out.rglob("*.part")) and not list(out.glob("cases/*/*.partial"))


@pytest.mark.parametrize("edit, message", [
    (lambda s: s.replace("[optimisation]", "[optimisation]\ncolour = 1"), r"\[optimisation\] unknown key.*colour"),
    (lambda s: s.replace("landscape_n = 5", 'landscape_n = "five"'), r"optimisation.landscape_n\] must be an integer"),
    (lambda s: s.replace("shorten = 0.25", "shorten = 3.0"), r"verification.shorten\] value 3.0 outside"),
    (lambda s: s.replace('manoeuvres = ["iso3888_1_dlc"]', 'manoeuvres = ["moose"]'), "unknown manoeuvre 'moose'"),
    (lambda s: 'vehicle = "nowhere.toml"\n' + s.replace('schema = "suspopt.run/1"', ""), "vehicle file not found"),
    (lambda s: s.replace('rear_case = "hc_linear"', 'rear_case = "qc_linear_random"'), "needs a half-car case"),
    (lambda s: s.replace('cases = ["qc_linear_random", ', 'cases = ["qc_nope", '), "unknown case 'qc_nope'"),
    (lambda s: s.replace("shorten = 0.25", 'shorten = 0.25\nload_state = "laden"'),
     r"verification.load_state\] unknown load state 'laden'; the vehicle's states are empty, half, gvw"),
    (lambda s: s.replace("workers = 2", "workers = 2\nseed = -5"), r"\[verification.seed\] value -5 outside"),
])
def test_bad_config_stops_before_any_work(tmp_path, edit, message, capsys):
    text = edit(QUICK)
    if not text.lstrip().startswith("schema"):
        text = 'schema = "suspopt.run/1"\n' + text
    cfg = _write(tmp_path, text)
    with pytest.raises(DataFileError, match=message):
        load_config(cfg)
    out = tmp_path / "out"
    assert main(["run", str(cfg), "--out", str(out), "--quiet"]) == 2
    assert not out.exists()
    err = capsys.readouterr().err
    assert err.startswith("suspopt: error:") and "Traceback" not in err


def test_missing_config_file(tmp_path, capsys):
    assert main(["run", str(tmp_path / "none.toml"), "--out", str(tmp_path / "o")]) == 2
    assert "configuration file not found" in capsys.readouterr().err


def test_default_config_is_the_paper_study():
    c = load_config()
    assert len(c.cases) == 6 and c.manoeuvres == ("iso3888_1_dlc", "fishhook", "combined")
    assert c.load_state == "empty"  # the handling standards' test mass; the lumped cases stay at half payload
    assert [s.name for s in c.sets] == ["initial", "linear optimum", "nonlinear optimum", "initial, linearised"]
    assert c.landscape and c.landscape_n == 40 and c.duration_scale == 1.0 and c.shorten == 1.0


def _case_file(tmp_path, name, edits, file="case.toml"):
    root = resources.files("lumped") / "data" / "cases"
    text = next(p for p in root.iterdir() if p.name.endswith(f"_{name}.toml")).read_text()
    for old, new in edits:
        assert old in text, old
        text = text.replace(old, new)
    return _write(tmp_path, text, file)


def test_unstable_bounds_keep_the_finished_optimum(tmp_path, capsys):
    # a damper scale up to 200 is far too stiff for the 1 ms step: those landscape points are marked
    # and counted, the optimum and result.json are kept (the case is given by path)
    path = _case_file(tmp_path, "qc_linear_random", [("upper = [2.5, 2.5]", "upper = [2.5, 200.0]"),
                                                      ("duration = 20.0", "duration = 4.0"),
                                                      ("length = 340.0", "length = 80.0"), ("n = 40", "n = 8")])
    out = tmp_path / "out"
    assert main(["optimise", str(path), "--out", str(out), "--no-figures", "--quiet"]) == 0
    printed = capsys.readouterr().out
    doc = json.loads((out / "result.json").read_text())
    land = doc["landscape"]
    assert land["failed_points"] > 0 and "too large for a stable quarter car simulation" in land["failure"]
    flat = [v for row in land["value"] for v in row]
    assert flat.count(None) == land["failed_points"] and land["grid_minimum"]["value"] is not None
    assert all(math.isfinite(v) for v in doc["optimum"].values()) and doc["optimisation"]["converged"]
    assert doc["optimisation"]["global_stage"]["n_failed"] == land["failed_points"]
    assert f"{land['failed_points']} failed points" in printed


def test_case_files_by_path_work_wherever_names_do(tmp_path):
    path = _case_file(tmp_path, "qc_linear_random", [("duration = 20.0", "duration = 4.0")], "my_front.toml")
    cfg = _write(tmp_path, f"""
schema = "suspopt.run/1"
[optimisation]
cases = ["{path}", "hc_linear"]
landscape = false
duration_scale = 0.3
[verification]
manoeuvres = []
[[verification.sets]]
name = "linear optimum"
front_case = "{path}"
rear_case = "hc_linear"
[outputs]
figures = false
rrd = false
report = false
""")
    doc = run_pipeline(cfg, tmp_path / "out", progress=False)
    assert doc["status"] == "complete" and set(doc["cases"]) == {"qc_linear_random", "hc_linear"}
    front = doc["sets"]["linear optimum"]["front"]
    assert front["damper_scale"][0] == doc["cases"]["qc_linear_random"]["optimum"]["damper"]


def test_a_local_optimum_is_reported_in_result_json(tmp_path, capsys):
    # the paper's single SLSQP run from the start on case 3 stops in a local optimum; its landscape has a
    # lower point, so the run is not "converged", and result.json and the printout say where and by how much
    path = _case_file(tmp_path, "qc_nonlinear_damper", [("n = 40", "n = 10")])
    out = tmp_path / "out"
    assert main(["optimise", str(path), "--global-stage", "none", "--out", str(out), "--no-figures", "--quiet"]) == 1
    printed = capsys.readouterr().out
    doc = json.loads((out / "result.json").read_text())
    o = doc["optimisation"]
    assert o["converged"] is False and o["method_success"] is True and o["gap"] > 1e-3
    assert o["external_best"]["where"] == "10 x 10 landscape" and o["external_best"]["value"] < o["value"]
    assert "NOT the best design evaluated" in o["message"] and "NOT the best design evaluated" in printed


def test_an_unstable_start_is_a_clear_error(tmp_path, capsys):
    path = _case_file(tmp_path, "qc_linear_random", [("upper = [2.5, 2.5]", "upper = [2.5, 200.0]"),
                                                      ("start = [1.0, 1.0]", "start = [1.0, 150.0]")])
    assert main(["optimise", str(path), "--out", str(tmp_path / "out"), "--no-figures", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "the start design" in err and "too large for a stable quarter car simulation" in err
    assert "Traceback" not in err


def test_ride_key_runs_the_cross_fidelity_comparison_in_every_load_state(serial_part):
    """The ride key (in the serial part of the quick job: two sets, in this process) runs every set in
    every load state on the full car and the lumped models, records each full-car run, and writes the
    cross_fidelity block (schema-valid), its figures and the report's section."""
    out, doc, _ = serial_part
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk["status"] == "complete"
    schema = json.loads((resources.files("pipeline") / "data" / "summary.schema.json").read_text())
    jsonschema.validate(on_disk, schema)
    block = on_disk["cross_fidelity"]["ride_iso8608"]
    assert set(block["load_states"]) == {"empty", "half", "gvw"}
    for ls, b in block["load_states"].items():
        assert set(b["sets"]) == {"initial", "linear optimum"}
        for s in b["sets"].values():
            assert s["lumped"] and s["full_car"]
            for k, v in s["full_car"].items():
                assert math.isfinite(v) and v >= 0.0, (ls, k, v)
        # the two fidelities are compared set against set: the initial set is the reference (no change)
        assert all(v == 0.0 for v in b["sets"]["initial"]["change"]["full_car"].values())
    mcaps = [f for f in on_disk["outputs"]["mcap"] if f.startswith("verification/ride_iso8608__")]
    assert len(mcaps) == 6 and all((out / f).stat().st_size > 0 for f in mcaps)
    for f in mcaps:
        assert on_disk["files"][f]["status"] == "complete"
    assert block["figures"] and all((out / f).is_file() for f in block["figures"])
    html = (out / "report.html").read_text()
    section = html[html.index("id='cross-fidelity'"):]
    assert "linear optimum" in section[:section.index("</section>")]
    assert doc["cross_fidelity"]["ride_iso8608"]["agree"] in (True, False)


def _numbers(d: dict) -> dict:
    """A summary's numbers: without wall times, file paths and records that say where and when it ran."""
    from pipeline.plain import jsonable

    d = json.loads(json.dumps(jsonable(d)))
    for c in d["cases"].values():
        c.pop("wall_time_s", None)
    for runs in d["verification"].values():
        for r in runs.values():
            r.pop("wall_time_s", None)
            r.pop("mcap", None)
    for block in d.get("cross_fidelity", {}).values():
        block.pop("figures", None)
    return d


def test_one_worker_and_no_early_start_give_the_same_numbers(quick_run, serial_part):
    """The quick job on two workers with early start (the fixed set's runs beside the cases, the case
    figures drawn while the full car runs) and on one worker with its stages one after the other: the
    same numbers to the last bit, the same outputs listed.

    The serial run is a part of the quick job (SERIAL_PART; its other cases and the other set are in
    the engine part): a quarter-car and a half-car case with landscapes and figures, the fixed set and
    the set from their optima in the lane change, the replay and the report (and the cross-fidelity ride,
    which the quick job does not have: its outputs are left out of the lists compared)."""
    out, doc, cfg = quick_run
    _, doc2, _ = serial_part
    cases, sets = SERIAL_PART
    b = _numbers(doc2)
    a = _as_part(_numbers(doc), b, cases, sets)
    for key in ("cases", "sets", "verification", "comparison", "findings"):
        diff = _difference(a[key], b[key], key)
        assert diff is None, diff
    part = tuple([f"cases/{c}/" for c in cases] + ["verification/"])
    ride = "verification/ride_iso8608"
    assert [f for f in doc2["outputs"]["figures"] if not f.startswith(ride)] == \
        [f for f in doc["outputs"]["figures"] if f.startswith(part)]
    assert [f for f in doc2["outputs"]["mcap"] if not f.startswith(ride)] == \
        [f for f in doc["outputs"]["mcap"] if f.split("__")[1][:-5] in ("initial", "linear_optimum")]
    assert doc2["timings_s"]["cases_figures"] > 0.0 and doc["timings_s"]["cases_figures"] > 0.0
    # the figures listed in each case's result.json are there
    for c in doc["cases"].values():
        listed = json.loads((out / c["result_file"]).read_text())["figures"]
        assert listed and [f.rsplit("/", 1)[-1] for f in c["figures"]] == listed


def test_ride_runs_on_the_engine_equal_the_comparison_in_process(engine_part, tmp_path):
    """The cross-fidelity ride runs made on two workers (the fixed set's submitted before any case runs)
    give the block compare_ride computes running every set itself in this process; a resume reuses every
    ride recording."""
    from fullcar_bullet.ride_compare import compare_ride
    from lumped.vehicle.description import load_vehicle
    from lumped.vehicle.suspension_set import SuspensionSet

    out, doc, cfg = engine_part
    sets = [SuspensionSet.from_dict(d) for d in doc["sets"].values()]
    assert [s.name for s in sets] == ENGINE_PART[1]
    direct = compare_ride(sets, load_vehicle(), "ride_iso8608", shorten=0.25)
    from pipeline.plain import jsonable

    diff = _difference(_numbers(doc)["cross_fidelity"]["ride_iso8608"], json.loads(json.dumps(jsonable(direct))),
                       "ride")
    assert diff is None, diff
    # the resume in a copy of the folder (the other tests read the original)
    shutil.copytree(out, tmp_path / "out")
    again = run_pipeline(cfg, tmp_path / "out", progress=False, resume=True)
    rides = [f for f in doc["outputs"]["mcap"] if f.startswith("verification/ride_iso8608__")]
    assert len(rides) == 6 and set(rides) <= set(again["reused"])
    diff = _difference(_numbers(doc)["cross_fidelity"], _numbers(again)["cross_fidelity"], "resumed")
    assert diff is None, diff
