"""Technique parameters: ``--technique NAME:KEY=VALUE`` (``realtime.registry.TechniqueSpec``) and a
scene file's ``[technique.NAME]`` table, through the pipeline to the technique's constructor, the
record, the output folder and the baseline key."""

import json
from pathlib import Path

import pytest

from groovebench import baselines as B
from groovebench.compare import Settings, case_folder
from groovebench.techniques_pipeline import prepare_techniques, scene_parameters
from realtime.techniques import TechniqueSpec, UnknownTechniqueError, base_name, parse_specs, parse_value
from scenes.loader import SceneError, load_scene
from tests.conftest import CATALOGUE, catalogue_scene
from tests.test_cli import assert_refused, groovebench, snapshot

V_GROOVE = CATALOGUE / "v_groove.toml"


def _with_table(tmp_path: Path, table: str) -> Path:
    """v_groove.toml with ``table`` appended, in ``tmp_path``."""
    path = tmp_path / "v_groove.toml"
    path.write_text(V_GROOVE.read_text() + "\n" + table)
    return path


# --------------------------------------------------------------------------- the option's form

def test_values_parse_as_int_float_bool_and_str():
    assert [parse_value(t) for t in ("256", "-3", "0.5", "1e-3", "true", "false", "linear", "nan")] == \
        [256, -3, 0.5, 1e-3, True, False, "linear", "nan"]
    assert isinstance(parse_value("256"), int) and isinstance(parse_value("2.0"), float)
    assert parse_value("1e999") == "1e999"  # not finite: not a number


def test_a_spec_names_its_parameters_in_its_label_and_gives_its_option_back():
    specs = parse_specs("normal_map:resolution=256:anisotropy=2.0,grooves")
    assert specs == [TechniqueSpec("normal_map", (("resolution", 256), ("anisotropy", 2.0))), TechniqueSpec("grooves")]
    assert [s.label for s in specs] == ["normal_map[resolution=256,anisotropy=2.0]", "grooves"]
    assert [parse_specs(s.option)[0] for s in specs] == specs
    assert base_name(specs[0].label) == "normal_map"
    assert B._option_of(specs[0].label) == specs[0].option


def test_without_parameters_keys_and_folders_are_the_names_alone(tmp_path):
    """Records, baseline keys and folders from before parameters keep their names."""
    scene = catalogue_scene("v_groove")
    view, light = scene.views[0], scene.lights[0]
    for name in ("grooves", "normal_map", "plain"):
        (spec,) = parse_specs(name)
        assert spec.label == name
        assert B.entry_key({"technique": spec.label, "view": view.name, "light": light.name, "mode": "center"}) == \
            f"{name}/{view.name}-{light.name}-center"
        assert case_folder(tmp_path, scene, view, light, Settings(), spec.label) == \
            tmp_path / scene.name / name / f"{view.name}-{light.name}-center"


@pytest.mark.parametrize("text, fragment", [
    ("normal_map:foo=1", "unknown parameter(s) foo; it takes: resolution, edge_samples, anisotropy"),
    ("nope", "unknown name 'nope'"),
    ("normal_map:resolution", "expected KEY=VALUE"),
    ("normal_map:resolution=a/b", "value 'a/b' must be"),
    ("normal_map:resolution=64:resolution=128", "resolution is given twice"),
    (",", "no name given"),
])
def test_bad_specs_are_the_registrys_errors(text, fragment):
    with pytest.raises(UnknownTechniqueError) as exc:
        parse_specs(text)
    assert fragment in str(exc.value)


def test_the_cli_refuses_an_unknown_parameter_with_exit_2(tmp_path):
    proc = groovebench("compare", V_GROOVE, "--technique", "normal_map:foo=1", "--out", tmp_path / "out")
    assert_refused(proc, "option --technique", "unknown parameter(s) foo", "resolution")
    assert not (tmp_path / "out").exists()


# --------------------------------------------------------------------------- scene files

def test_a_scene_files_table_is_read_as_a_frozen_mapping(tmp_path):
    scene = load_scene(_with_table(tmp_path, "[technique.normal_map]\nresolution = 64\nanisotropy = 2.0\n"))
    assert dict(scene.technique_params["normal_map"]) == {"resolution": 64, "anisotropy": 2.0}
    with pytest.raises(TypeError):
        scene.technique_params["normal_map"]["resolution"] = 128  # read-only
    assert dict(catalogue_scene("v_groove").technique_params) == {}


@pytest.mark.parametrize("table, field, fragment", [
    ("[technique.normal_map]\nresolution = [64]\n", "technique.normal_map.resolution", "expected a number"),
    ("[technique.normal_map]\nresolution = nan\n", "technique.normal_map.resolution", "must be finite"),
    ("[technique]\nnormal_map = 3\n", "technique.normal_map", "expected a table of parameters"),
    ('[technique."a/b"]\nx = 1\n', "technique.a/b", "not a safe name"),
    ('[technique.normal_map]\n"9x" = 1\n', "technique.normal_map.9x", "a parameter name"),
])
def test_a_bad_table_is_the_files_error(tmp_path, table, field, fragment):
    with pytest.raises(SceneError) as exc:
        load_scene(_with_table(tmp_path, table))
    assert exc.value.field == field and fragment in exc.value.problem


def test_a_scene_files_parameters_reach_the_technique_and_the_command_line_wins(tmp_path, gl_context):
    scene = load_scene(_with_table(tmp_path, "[technique.normal_map]\nresolution = 64\nedge_samples = 2\n"))
    (from_file,) = prepare_techniques(scene, ["normal_map"]).values()
    assert from_file.technique_facts.extras["resolution"] == (64, 64)
    assert from_file.technique_facts.name == "normal_map"  # the file's own parameters are the scene's: no label
    assert from_file.facts["technique_params"] == {"resolution": 64, "edge_samples": 2}
    (spec,) = parse_specs("normal_map:resolution=128")
    ((label, ready),) = prepare_techniques(scene, [spec]).items()
    assert label == ready.technique_facts.name == "normal_map[resolution=128]"
    assert ready.technique_facts.extras["resolution"] == (128, 128)
    assert scene_parameters(scene, spec) == {"resolution": 128, "edge_samples": 2}


def test_a_key_the_technique_does_not_take_is_the_scene_files_error(tmp_path):
    path = _with_table(tmp_path, "[technique.normal_map]\nresolutoin = 64\n")
    scene = load_scene(path)  # the loader cannot know the techniques (scenes/ sits below realtime/)
    with pytest.raises(SceneError) as exc:
        scene_parameters(scene, TechniqueSpec("normal_map"))
    assert exc.value.field == "technique.normal_map.resolutoin" and "unknown parameter(s) resolutoin" in exc.value.problem
    proc = groovebench("compare", path, "--technique", "normal_map", "--out", tmp_path / "out")
    assert_refused(proc, str(path), "technique.normal_map", "resolutoin")


def test_compare_names_records_and_folders_by_the_label(tmp_path, gl_context):
    from groovebench.techniques_pipeline import compare_techniques

    scene = catalogue_scene("v_groove").with_resolution(16, 12)
    fast = Settings(size=(16, 12), timing_frames=1, timing_warmup=0, timing_rounds=1, timing_budget_ms=0.0)
    prepared = prepare_techniques(scene, parse_specs("normal_map:resolution=64,grooves"))
    records = compare_techniques(scene, prepared, scene.views[1], scene.lights[0], fast, tmp_path)
    assert [r["technique"] for r in records] == ["normal_map[resolution=64]", "grooves"]
    normal_map, grooves = records
    assert normal_map["technique_params"] == {"resolution": 64} and grooves["technique_params"] == {}
    assert normal_map["resolution"] == "64x64" and normal_map["passed"] is None  # a peer, not judged
    assert grooves["passed"] is True  # still the method under test
    for r in records:
        assert (tmp_path / r["images"]["realtime_png"]).parent.parent.name == r["technique"]


def test_a_value_the_technique_refuses_exits_2_before_anything_is_written_or_deleted(tmp_path):
    """Refused by the checks, not midway: the output folder, an earlier crash's log included
    (which a run that got past its checks removes), stays as it was."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "groovebench-error.log").write_text("an earlier crash")
    before = snapshot(out)
    for command in (["bench", V_GROOVE], ["costs"]):
        proc = groovebench(*command, "--technique", "normal_map:resolution=100", "--out", out)
        # named as the option it came from, as an unknown name or key is
        assert_refused(proc, "option --technique: normal_map: resolution: must be a power of two up to 2048, got 100")
        assert snapshot(out) == before


def test_a_labelled_techniques_baseline_entries_are_kept_by_a_later_update(tmp_path):
    """``baselines update --technique normal_map:resolution=64`` writes entries under the label; a
    later update of another technique keeps them, as it keeps the bare name's; a label whose name
    is not registered is dropped like an unknown name."""
    from tests.test_regression import _record

    scene = catalogue_scene("v_groove")
    labelled = _record(scene, technique="normal_map[resolution=64]")
    stray = _record(scene, technique="nope[x=1]")
    B.update_scene(tmp_path, scene, [labelled, stray], "first")
    assert set(json.loads((tmp_path / "v_groove.json").read_text())["entries"]) == \
        {"normal_map[resolution=64]/oblique-key-center", "nope[x=1]/oblique-key-center"}
    B.update_scene(tmp_path, scene, [_record(scene, technique="grooves")], "second")
    assert set(json.loads((tmp_path / "v_groove.json").read_text())["entries"]) == \
        {"normal_map[resolution=64]/oblique-key-center", "grooves/oblique-key-center"}
    assert B.accept_commands("scenes/catalogue/v_groove.toml", technique="normal_map[resolution=64]")[-1].endswith(
        "--technique normal_map:resolution=64")


@pytest.mark.parametrize("text, fragment", [
    ("normal_map:resolution=abc", "parameter resolution: expected int (its default is 1024), got 'abc'"),
    ("normal_map:resolution=64.0", "expected int"),
    ("normal_map:resolution=true", "expected int"),
    ("normal_map:anisotropy=yes", "parameter anisotropy: expected float"),
    ("grooves:extra_defines=x", "parameter extra_defines: takes no value from text"),
])
def test_a_value_of_the_wrong_type_is_refused_by_the_registry(text, fragment):
    from realtime.techniques import TechniqueParameterError

    with pytest.raises(TechniqueParameterError) as exc:
        parse_specs(text)
    assert fragment in str(exc.value)
    assert parse_specs("normal_map:anisotropy=4")[0].kwargs == {"anisotropy": 4}  # an int will do for a float


def test_a_scene_files_value_of_the_wrong_type_is_the_files_error(tmp_path):
    scene = load_scene(_with_table(tmp_path, '[technique.normal_map]\nresolution = "64"\n'))
    with pytest.raises(SceneError) as exc:
        scene_parameters(scene, TechniqueSpec("normal_map"))
    assert exc.value.field == "technique.normal_map.resolution" and "expected int" in exc.value.problem


@pytest.mark.parametrize("params, fragment", [
    ({"resolution": 4096}, "resolution: must be a power of two up to 2048"),
    ({"edge_samples": 65}, "edge_samples: must be in [1, 64]"),
    ({"anisotropy": 17.0}, "anisotropy: must be in [1, 16]"),
])
def test_the_normal_maps_parameters_are_bounded(params, fragment, gl_context):
    """Parameters now come from command lines and scene files: a 2^40 resolution must be an input
    error, not an allocation that exhausts memory."""
    from realtime.normal_map import NormalMapError
    from realtime.techniques import create

    with pytest.raises(NormalMapError) as exc:
        create("normal_map", **params)
    assert fragment in str(exc.value)


DIGITS_401 = "9" * 401


@pytest.mark.parametrize("table, field, fragment", [
    (f"[technique.relief]\nmax_cone_ratio = {DIGITS_401}\n", "technique.relief.max_cone_ratio", "integer of 401 digits"),
    (f"[technique.mesh]\nslope_bias = {DIGITS_401}\n", "technique.mesh.slope_bias", "integer of 401 digits"),
])
def test_an_integer_too_long_is_the_loaders_error(tmp_path, table, field, fragment):
    with pytest.raises(SceneError) as exc:
        load_scene(_with_table(tmp_path, table))
    assert exc.value.field == field and fragment in exc.value.problem


@pytest.mark.parametrize("table, field, fragment", [
    ("[technique.bogus]\nx = 1\n", "technique.bogus", "unknown technique; known: "),
    ("[technique.relief]\nmax_cone_ratio = 1e6\n", "technique.relief.max_cone_ratio", "must be a number in (0, 64]"),
    ("[technique.relief]\ncone_steps = 0\n", "technique.relief.cone_steps", "cone_steps: must be an integer"),
    ('[technique.relief]\nmax_cone_ratio = "8"\n', "technique.relief.max_cone_ratio", "expected float"),
    ("[technique.relief]\nmin_steps = 32\nmax_steps = 16\n", "technique.relief", "max_steps: must be >= min_steps"),
])
def test_a_scene_files_bad_technique_table_names_file_table_and_key(tmp_path, table, field, fragment, gl_context):
    path = _with_table(tmp_path, table)
    with pytest.raises(SceneError) as exc:
        scene_parameters(load_scene(path), TechniqueSpec("relief"))
    assert str(exc.value).startswith(f"{path}: {field}: ") and fragment in exc.value.problem
    if "bogus" in table:
        assert "normal_map" in exc.value.problem and "relief" in exc.value.problem


def test_the_registry_refuses_an_integer_too_long_from_code_or_text():
    from realtime.techniques import TechniqueParameterError, check_values

    with pytest.raises(TechniqueParameterError, match="parameter max_cone_ratio: expected a finite float of at most 18"):
        check_values("relief", {"max_cone_ratio": 10**400})
    with pytest.raises(TechniqueParameterError, match="parameter slope_bias: expected a finite float"):
        check_values("mesh", {"slope_bias": -10**19})
    with pytest.raises(UnknownTechniqueError, match="relief': parameter max_cone_ratio: value"):
        parse_specs(f"relief:max_cone_ratio={DIGITS_401}")


def test_the_cli_refuses_a_401_digit_parameter_with_exit_2(tmp_path):
    proc = groovebench("compare", V_GROOVE, "--technique", f"relief:max_cone_ratio={DIGITS_401}", "--out", tmp_path / "out")
    assert_refused(proc, "option --technique", "max_cone_ratio")
    path = _with_table(tmp_path, f"[technique.relief]\nmax_cone_ratio = {DIGITS_401}\n")
    proc = groovebench("compare", path, "--technique", "relief", "--out", tmp_path / "out")
    assert_refused(proc, str(path), "technique.relief.max_cone_ratio", "401 digits")
