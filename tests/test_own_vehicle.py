"""Own vehicle, through the command line only (issue 17 item 5): ``suspopt template`` gives a folder with the
vehicle description, curves, tyre and run configuration; a user changes the van (a stiffer front spring
given in kN/m, a heavier front axle, a firmer damper curve), optimises a case on it and verifies the optimum
on the full car with ``verify --from-summary``. Each step must see the modified van, not the shipped one."""

from __future__ import annotations

import json
import re

import pytest

from pipeline.cli import main
from pipeline.mcap_io import read_metadata, read_recording


def _edit(path, old, new):
    text = path.read_text()
    assert old in text, old
    path.write_text(text.replace(old, new, 1))


@pytest.fixture(scope="module")
def my_van(tmp_path_factory):
    d = tmp_path_factory.mktemp("own") / "my_van"
    assert main(["template", str(d), "--name", "test van"]) == 0
    v = d / "vehicle.toml"
    _edit(v, 'rate = { value = 27000.0, unit = "N/m"', 'rate = { value = 33.0, unit = "kN/m"')
    _edit(v, 'front_axle_load = { value = 870.0,', 'front_axle_load = { value = 950.0,')
    curve = d / "curves" / "front_damper.csv"
    lines = curve.read_text().splitlines()
    firmer = [ln if not re.match(r"-?[\d.]+,-?[\d.]+$", ln) else
              f"{ln.split(',')[0]},{1.2 * float(ln.split(',')[1]):g}" for ln in lines]
    curve.write_text("\n".join(firmer) + "\n")
    run = d / "run.toml"
    text = run.read_text()
    text = re.sub(r"(?ms)^\[\[verification\.sets\]\].*?(?=^\[outputs\])", "", text)
    text = re.sub(r"^cases = \[.*\]$", 'cases = ["qc_nonlinear_damper"]', text, flags=re.M)
    text = re.sub(r"^landscape = true.*$", "landscape = false", text, flags=re.M)
    text = re.sub(r"^duration_scale = 1.0.*$", "duration_scale = 0.3", text, flags=re.M)
    text = re.sub(r"^manoeuvres = \[.*\]$", "manoeuvres = []", text, flags=re.M)
    # the cross-fidelity ride stays (on the engine's workers, which must load the modified van too),
    # shortened: the test checks which van its runs used, not their metrics
    text, n = re.subn(r"^shorten = 1.0 ", "shorten = 0.25", text, flags=re.M)
    assert n == 1
    text = text.replace("[outputs]", '[[verification.sets]]\nname = "my optimum"\nfront_case = "qc_nonlinear_damper"\n'
                                      'rear = { spring = "nonlinear", damper = "nonlinear" }\n\n[outputs]')
    text = re.sub(r"^figures = true$", "figures = false", text, flags=re.M)
    text = re.sub(r"^rrd = true.*$", "rrd = false", text, flags=re.M)
    run.write_text(text)
    return d


def test_template_optimise_and_verify_on_a_modified_vehicle(my_van, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", str(my_van / "run.toml"), "--out", str(out), "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert (summary["vehicle"]["name"], summary["vehicle"]["source_file"]) == ("test van", str(my_van / "vehicle.toml"))
    result = json.loads((out / "cases" / "qc_nonlinear_damper" / "result.json").read_text())
    assert result["vehicle"]["name"] == "test van"
    rides = [f for f in summary["outputs"]["mcap"] if f.startswith("verification/ride_iso8608__")]
    assert len(rides) == 3 and set(summary["cross_fidelity"]["ride_iso8608"]["load_states"]) == {"empty", "half", "gvw"}
    for f in rides:  # made in the engine's worker processes, on the modified van
        assert read_metadata(out / f)["suspopt.run"]["vehicle_name"] == "test van", f
    # the same case on the shipped van, by the paper's label: another optimum, so the modified van was used
    assert main(["optimise", "QC case 3", "--no-landscape", "--no-figures", "--out", str(tmp_path / "shipped"),
                 "--quiet"]) == 0
    shipped = json.loads((tmp_path / "shipped" / "result.json").read_text())
    assert shipped["vehicle"]["name"] != "test van"
    assert shipped["optimum"] != result["optimum"]
    assert summary["sets"]["my optimum"]["front"] == result["axle_setting"]
    capsys.readouterr()

    mcap = tmp_path / "dlc.mcap"
    assert main(["verify", "--from-summary", str(out / "summary.json"), "--set", "my optimum",
                 "--manoeuvre", "iso3888_1_dlc", "--shorten", "0.25", "--dt", "0.002", "--out", str(mcap),
                 "--quiet"]) == 0
    printed = capsys.readouterr()
    assert "iso3888_1_dlc with 'my optimum' on test van: peak roll" in printed.out
    assert "build time" not in printed.out + printed.err           # no pybullet banner
    record = read_recording(mcap)
    assert record.header.suspension == "my optimum" and record.summary["completed"] is True
    run = read_metadata(mcap)["suspopt.run"]
    assert run["vehicle_name"] == "test van" and run["vehicle_file"] == str(my_van / "vehicle.toml")
    vehicle = json.loads(run["vehicle_data"])
    assert vehicle["front"]["spring"]["rate"]["value"] == 33.0 and vehicle["front"]["spring"]["rate"]["unit"] == "kN/m"
    assert "<robot" in record.header.urdf


def test_verify_from_summary_names_what_is_wrong(my_van, tmp_path, capsys):
    summary = tmp_path / "summary.json"
    summary.write_text(json.dumps({"sets": {"a": {}, "b": {}}}))
    assert main(["verify", "--from-summary", str(summary), "--set", "c", "--manoeuvre", "iso3888_1_dlc"]) == 2
    assert f"{summary}: no set 'c'; it has: a, b" in capsys.readouterr().err
    assert main(["verify", "--from-summary", str(summary), "--manoeuvre", "iso3888_1_dlc"]) == 2
    assert "--from-summary needs --set NAME" in capsys.readouterr().err
    assert main(["template", str(my_van)]) == 2
    assert "exists and is not an empty folder" in capsys.readouterr().err


def test_cases_by_number_and_label_and_the_manoeuvre_list(capsys):
    from lumped.study.cases import list_cases, resolve_case_name

    names = list_cases()
    assert resolve_case_name("1") == names[0] and resolve_case_name("QC case 3") == "qc_nonlinear_damper"
    assert resolve_case_name("half car Case 1") == "hc_linear" and resolve_case_name("hc3") == "hc_roll"
    assert resolve_case_name("my_case.toml") == "my_case.toml"
    assert main(["optimise", "0"]) == 2 and "numbered 1 to" in capsys.readouterr().err
    assert main(["manoeuvres"]) == 0
    listed = capsys.readouterr().out
    assert "iso3888_1_dlc" in listed and "fishhook" in listed and "sine_with_dwell" in listed
