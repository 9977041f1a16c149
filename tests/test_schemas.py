"""The schema layer: shipped files validate against the shipped JSON Schemas, the shipped schemas are the
generated ones, and every loader turns bad input into a DataFileError naming the file and the key."""

import copy
import functools
import json
import tomllib
from importlib import resources
from pathlib import Path

import jsonschema
import pytest

from lumped.errors import DataFileError
from lumped.vehicle.description import load_vehicle
from lumped.vehicle.suspension_set import AxleSetting, SuspensionSet
from pipeline import schemas
from pipeline.cli import main
from pipeline.config import load_config

ROOT = Path(__file__).resolve().parents[1]


def _shipped_files() -> list[tuple[str, Path]]:
    files = [("vehicle", ROOT / "lumped" / "data" / "transit_connect.toml"),
             ("run", ROOT / "pipeline" / "data" / "default_run.toml")]
    files += [("manoeuvre", p) for p in sorted((ROOT / "fullcar_bullet" / "data" / "manoeuvres").glob("*.toml"))]
    files += [("suspension_set", p) for p in sorted((ROOT / "lumped" / "data" / "suspension_sets").glob("*.toml"))]
    files += [("sweep", p) for p in sorted((ROOT / "pipeline" / "data" / "sweeps").glob("*.toml"))]
    files += [("series", p) for p in sorted((ROOT / "pipeline" / "data" / "series").glob("*.toml"))]
    if "case" in schemas.file_kinds():
        files += [("case", p) for p in sorted((ROOT / "lumped" / "data" / "cases").glob("*.toml"))]
    return files


@functools.cache  # checking a schema against its metaschema is most of a validation's time: once per kind
def _validator(kind: str) -> jsonschema.protocols.Validator:
    schema = json.loads(schemas.shipped_path(kind).read_text())
    cls = jsonschema.validators.validator_for(schema)
    cls.check_schema(schema)
    return cls(schema)


def test_every_kind_has_a_shipped_schema_file_and_shipped_data():
    kinds = {kind for kind, _ in _shipped_files()}
    assert kinds == set(schemas.file_kinds()), kinds
    for kind in kinds:
        assert schemas.shipped_path(kind).is_file(), kind


@pytest.mark.parametrize("kind, path", _shipped_files(), ids=lambda v: v.name if isinstance(v, Path) else v)
def test_shipped_data_files_validate_against_their_json_schema(kind, path):
    data = tomllib.loads(path.read_text())
    errors = list(_validator(kind).iter_errors(data))
    assert not errors, [f"{'.'.join(map(str, e.absolute_path))}: {e.message}" for e in errors[:5]]


def test_written_suspension_sets_validate_against_the_schema():
    # what `suspopt run` writes into summary.json (and `suspopt verify` reads back)
    s = SuspensionSet("soft", front=AxleSetting(damper="nonlinear", spring_scale=(0.8, 0.9)),
                      rear=AxleSetting("nonlinear", "nonlinear", ride_height="free_length"))
    _validator("suspension_set").validate(json.loads(json.dumps(s.to_dict())))


def test_shipped_schemas_equal_freshly_generated_ones():
    for kind, schema in schemas.generate().items():
        shipped = schemas.shipped_path(kind).read_text()
        assert shipped == schemas.text(schema), f"{kind}: run `suspopt schemas` to regenerate"


def test_schemas_command_writes_every_kind(tmp_path, capsys):
    assert main(["schemas", "--out", str(tmp_path)]) == 0
    written = sorted(p.name for p in tmp_path.iterdir())
    assert written == sorted([f"{k}.schema.json" for k in schemas.file_kinds()] + ["recording.proto"])
    assert json.loads((tmp_path / "vehicle.schema.json").read_text()) == schemas.generate()["vehicle"]
    assert "wrote" in capsys.readouterr().out


# --- the JSON Schemas are as strict as the loaders where a schema can say it --------------------------

def _vehicle_data():
    return tomllib.loads((ROOT / "lumped" / "data" / "transit_connect.toml").read_text())


@pytest.mark.parametrize("edit", [
    lambda d: d["geometry"].update(wheelbase_typo=d["geometry"]["wheelbase"]),  # unknown key
    lambda d: d["steering"].pop("ratio"),  # missing key
    lambda d: d["front"]["spring"]["rate"].update(unit="lbf/in"),  # wrong unit
    lambda d: d["front"]["spring"]["rate"].update(unit="N/m", value=-1.0),  # out of range in the file's unit
    lambda d: d["mass"]["front_axle_load"].update(value=-900.0),  # out of range
    lambda d: d["mass"]["cg_height"].update(value="tall"),  # wrong type
    lambda d: d["front"]["damper"].update(type="cubic"),  # unknown characteristic type
    lambda d: d["rear"]["bump_stop"].pop("curve"),  # a table stop without its curve
])
def test_vehicle_json_schema_rejects_what_the_loader_rejects(edit):
    data = _vehicle_data()
    edit(data)
    assert list(_validator("vehicle").iter_errors(data))


def test_manoeuvre_json_schema_rejects_bad_tables():
    path = ROOT / "fullcar_bullet" / "data" / "manoeuvres" / "combined.toml"
    good = tomllib.loads(path.read_text())
    v = _validator("manoeuvre")
    for edit in (lambda d: d["speed"].pop("entry_kmh"), lambda d: d["road"].update(friction=3.0),
                 lambda d: d["road"]["parts"][1].update(bump_hieght=0.04), lambda d: d.update(type="slalom")):
        data = copy.deepcopy(good)
        edit(data)
        assert list(v.iter_errors(data))


# --- loaders: bad input names the file and the key -------------------------------------------------

VEHICLE = ROOT / "lumped" / "data" / "transit_connect.toml"


def _write_vehicle(tmp_path, old, new):
    text = VEHICLE.read_text()
    assert old in text, old
    (tmp_path / "curves").symlink_to(VEHICLE.parent / "curves")
    path = tmp_path / "van.toml"
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize("old, new, message", [
    ('rate = { value = 27000.0, unit = "N/m"', 'rate = { value = 27.0, unit = "lbf/in"',
     "[front.spring.rate] unit must be 'N/m' or the same with other prefixes (N/m, N/mm, N/cm, kN/m, kN/mm, "
     "kN/cm), got 'lbf/in'"),
    ('[steering]\n', '[steering]\ncolour = "red"\n', "[steering] unknown key(s) colour; allowed: ackermann_fraction"),
    ('[aero]\ndrag_area', '[aero]\ndrag_aera', "[aero] unknown key(s) drag_aera"),
    ('nominal_load = { value = 4200.0,', 'nominal_load = { value = true,',
     "[tyre.nominal_load.value] must be a number"),
    ('wheel_mass = { value = 19.0,', 'wheel_mass = { value = 500.0,',
     "[mass.wheel_mass] value 500.0 outside the plausible range [1, 200] kg"),
    ('driven_axle = "front"', 'driven_axle = "middle"', "[driveline.driven_axle] must be one of front, rear"),
    ('schema = "suspopt.vehicle/1"', 'schema = "suspopt.vehicle/2"', "[schema] must be one of suspopt.vehicle/1"),
    ('[aero]\ndrag_area = { value = 1.0, unit = "m^2", ', '[aero]\ndrag_area = { value = 1.0, ',
     "[aero.drag_area] missing key 'unit'"),
    ('clearance = { value = 0.090,', 'clearance = { value = "0.090",',
     "[front.rebound_stop.clearance.value] must be a number, got '0.090'"),
])
def test_vehicle_errors_name_the_file_and_the_key(tmp_path, old, new, message):
    path = _write_vehicle(tmp_path, old, new)
    with pytest.raises(DataFileError) as err:
        load_vehicle(path)
    assert str(err.value).startswith(f"{path}: "), str(err.value)
    assert message in str(err.value)


def test_units_with_other_prefixes_are_converted(tmp_path):
    """27 kN/m is 27000 N/m, 90 mm is 0.090 m, and the source says what was given; the vehicle is otherwise
    the shipped one."""
    text = VEHICLE.read_text()
    for old, new in (('rate = { value = 27000.0, unit = "N/m"', 'rate = { value = 27.0, unit = "kN/m"'),
                     ('clearance = { value = 0.090, unit = "m"', 'clearance = { value = 90.0, unit = "mm"')):
        assert old in text, old
        text = text.replace(old, new, 1)
    (tmp_path / "curves").symlink_to(VEHICLE.parent / "curves")
    if (VEHICLE.parent / "tyres").is_dir():
        (tmp_path / "tyres").symlink_to(VEHICLE.parent / "tyres")
    (tmp_path / "van.toml").write_text(text)
    converted, shipped = load_vehicle(tmp_path / "van.toml"), load_vehicle()
    assert converted.front.spring == shipped.front.spring and converted.front.spring.coefficient == 27000.0
    assert converted.front.rebound_stop.clearance == shipped.front.rebound_stop.clearance == 0.090
    assert converted.provenance["front.spring.rate"].endswith("(given as 27 kN/m)")
    (tmp_path / "x").mkdir()
    with pytest.raises(DataFileError, match=r"unit must be 'N/m' or the same with other prefixes \(N/m, N/mm"):
        load_vehicle(_write_vehicle(tmp_path / "x", 'rate = { value = 27000.0, unit = "N/m"',
                                    'rate = { value = 154.0, unit = "lbf/in"'))


@pytest.mark.parametrize("data, message", [
    ({"name": "a", "front": {"damper": "nonlinaer"}, "rear": {}},
     "[front.damper] must be one of linear, nonlinear, got 'nonlinaer'"),
    ({"name": "a", "front": {}, "rear": {"spring_scale": [1.0, 2.0, 3.0]}},
     "[rear.spring_scale] must be a positive number or a"),
    ({"name": "a", "front": {}, "rear": {"damper_scale": "1.0"}}, "[rear.damper_scale] must be a positive number"),
    ({"name": "a", "front": {}, "rear": {"damper_scale": 0.0}}, "[rear.damper_scale] must be a positive number"),
    ({"name": "a", "front": {"ride_height": "low"}, "rear": {}},
     "[front.ride_height] must be one of preserved, free_length"),
    ({"name": "a", "front": {}, "rear": {}, "middle": {}},
     "[top level] unknown key(s) middle; allowed: front, name, rear"),
    ({"name": 3, "front": {}, "rear": {}}, "[name] must be a string, got 3"),
    ({"name": "a", "front": {}}, "[top level] missing key 'rear'"),  # a missing axle is not linear/linear
    ({}, "[top level] missing keys 'front', 'rear'"),
])
def test_suspension_set_errors_name_the_file_and_the_key(tmp_path, data, message):
    path = tmp_path / "set.json"
    path.write_text(json.dumps(data))
    with pytest.raises(DataFileError) as err:
        SuspensionSet.load(path)
    assert str(err.value).startswith(f"{path}: ") and message in str(err.value), str(err.value)


def test_axle_setting_is_checked_where_it_is_built():
    # the same rules whether the setting comes from a file or from code
    with pytest.raises(DataFileError, match=r"\[damper\] must be one of linear, nonlinear"):
        AxleSetting(damper="nonlinaer")
    with pytest.raises(DataFileError, match=r"\[spring_scale\] must be a positive number"):
        AxleSetting(spring_scale=(1.0, -1.0))
    assert AxleSetting(spring_scale=0.8).spring_scale == (0.8, 0.8)


def _config(tmp_path, old, new):
    text = (ROOT / "pipeline" / "data" / "default_run.toml").read_text()
    assert old in text, old
    path = tmp_path / "run.toml"
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize("old, new, message", [
    ("workers = 2", "workers = 2.0", "[verification.workers] must be an integer, got 2.0"),
    ("figures = true", 'figures = "yes"', "[outputs.figures] must be true or false, got 'yes'"),
    ("figures = true", "figures = 1", "[outputs.figures] must be true or false, got 1"),
    ("landscape_n = 40", "landscape_n = 1", "[optimisation.landscape_n] value 1 outside the allowed range [2, 400]"),
    ('name = "initial"', 'name = "initial"\ncolour = 1', "[verification.sets[0]] unknown key(s) colour"),
    ('front = { spring = "linear", damper = "nonlinear" }', 'front = { spring = "linear", damper = "nonlinaer" }',
     "[verification.sets[0].front.damper] must be one of linear, nonlinear, got 'nonlinaer'"),
    ('rear_case = "hc_linear"', 'rear_case = "hc_linear"\nrear = {}', "[verification.sets[1]] give either rear or"),
    ('name = "initial"', 'name = ""', "[verification.sets[0].name] must be a non-empty string"),
    ('schema = "suspopt.run/1"\n', "", "[top level] missing key 'schema'"),
    ('method = ""', 'method = "newton"', "[optimisation.method] must be one of \"\", slsqp, nelder-mead"),
    ('manoeuvres = ["iso3888_1_dlc", "fishhook", "combined"]', 'manoeuvres = ["fishhook", "fishhook"]',
     "[verification.manoeuvres] repeats a name"),
])
def test_run_config_errors_name_the_file_and_the_key(tmp_path, old, new, message):
    path = _config(tmp_path, old, new)
    with pytest.raises(DataFileError) as err:
        load_config(path)
    assert str(err.value).startswith(f"{path}: ") and message in str(err.value), str(err.value)


def _case_data():
    return tomllib.loads(next((ROOT / "lumped" / "data" / "cases").glob("*_qc_linear_chirp.toml")).read_text())


@pytest.mark.parametrize("edit, message", [
    (lambda d: d["simulation"].update(speed=True), "[simulation.speed] must be a number, got True"),
    (lambda d: d["simulation"].update(dt=1.0), "[simulation.dt] value 1.0 outside the allowed range [1e-05, 0.01]"),
    (lambda d: d["simulation"].pop("duration"), "[simulation] missing key 'duration'"),
    (lambda d: d["simulation"].update(transient_cut=50.0), "[simulation.transient_cut] must be shorter than"),
    (lambda d: d["road"].update(amplitud=0.01), "[road] unknown key(s) amplitud; allowed: amplitude"),
    (lambda d: d["road"].update(type="gravel"), "[road.type] must be one of chirp"),
    (lambda d: d["design"].update(lower=[0.4]), "[design] lower must be a list of 2 numbers (one per variable)"),
    (lambda d: d["design"].update(upper=[2.5, -1.0]), "[design.upper[1]] value -1.0 outside the allowed range (0,"),
    (lambda d: d["design"].update(start="prev"), "[design.start] must be a list or one of previous, got 'prev'"),
    (lambda d: d["design"].update(variables=["spring", "spring"]), "[design] design variables repeat"),
    (lambda d: d["optimiser"].update(max_iterations=10.5), "[optimiser.max_iterations] must be an integer"),
    (lambda d: d["reference"].update(ride_height="preserved"), "[reference] unknown key(s) ride_height"),
    (lambda d: d["reference"].update(damper_scale=[1.0]), "[reference.damper_scale] must be a positive number"),
    (lambda d: d.pop("reference"), "[reference] the objective needs a reference suspension"),
    (lambda d: d.update(landscape={"n": 500}), "[landscape.n] value 500 outside the allowed range [2, 400]"),
    (lambda d: d.update(schema="suspopt.case/0"), "[schema] must be one of suspopt.case/1, got 'suspopt.case/0'"),
])
def test_case_errors_name_the_file_and_the_key(edit, message):
    from lumped.study.cases import case_from_dict

    d = _case_data()
    edit(d)
    with pytest.raises(DataFileError) as err:
        case_from_dict(d, "my_case.toml")
    assert str(err.value).startswith("my_case.toml: ") and message in str(err.value), str(err.value)


def test_run_config_raw_is_the_plain_file_data():
    c = load_config()
    shipped = tomllib.loads((resources.files("pipeline") / "data" / "default_run.toml").read_text())
    assert c.raw == shipped and type(c.raw) is dict
