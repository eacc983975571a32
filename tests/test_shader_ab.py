"""groovebench shader-ab: other shader sources timed against this tree's over one packing, with
their deployed images compared pixel by pixel (groovebench/studies/shader_ab.py)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from groovebench.studies.shader_ab import (HERE, ShaderSourceSpecError, ab_scene, check_sources,
                                           extract_sources)
from realtime.shaders import SHADER_DIR
from tests.conftest import catalogue_scene

ROOT = Path(__file__).resolve().parent.parent


def _copy_of_the_shaders(tmp_path: Path, name: str, edit=None) -> Path:
    folder = tmp_path / name
    shutil.copytree(SHADER_DIR, folder)
    if edit:
        path = folder / "grooves.frag.glsl"
        path.write_text(edit(path.read_text()))
    return folder


def _shifted_profiles(text: str) -> str:
    # the suite's own deliberate error (grooves.frag.glsl): every profile point off the base
    # surface moves 0.0005 groove units in h
    return text.replace("#version 330 core\n", "#version 330 core\n#define PROFILE_OFFSET 0.0005\n", 1)


def test_a_copy_of_the_shaders_draws_the_same_image_and_a_changed_one_does_not(gl_context, tmp_path):
    scene = catalogue_scene("star8").with_resolution(64, 48)
    same = _copy_of_the_shaders(tmp_path, "same")
    shifted = _copy_of_the_shaders(tmp_path, "shifted", _shifted_profiles)
    sources = extract_sources(check_sources([str(same), str(shifted)]), tmp_path)
    records = ab_scene(scene, sources, frames=1, warmup=0, rounds=1, ctx=gl_context)
    assert [r["view"] for r in records] == [v.name for v in scene.views]
    for r in records:
        assert r["pixels_differing"][str(same)] == 0
        assert r["pixels_differing"][str(shifted)] > 0
        assert set(r["frame_ms"]) == {HERE, str(same), str(shifted)}
        assert all(ms > 0 for ms in r["frame_ms"].values()) and r["plain_ms"] > 0
        assert r["ratio_to_here"][str(same)] == pytest.approx(r["frame_ms"][str(same)] / r["frame_ms"][HERE])
        # the same source makes the same code; the deliberate error adds some
        sizes = r["program_bytes"]
        if sizes[HERE] is None:  # a driver that offers no binary format: every source's is None
            assert set(sizes.values()) == {None}
        else:
            assert sizes[str(same)] == sizes[HERE] > 0 and sizes[str(shifted)] != sizes[HERE]


def test_a_programs_binary_grows_with_its_code(gl_context):
    from realtime.gl import is_software, program_binary

    vertex = "#version 330 core\nin vec2 p;\nvoid main() { gl_Position = vec4(p, 0.0, 1.0); }"
    constant = gl_context.program(vertex_shader=vertex, fragment_shader=(
        "#version 330 core\nout vec4 c;\nvoid main() { c = vec4(1.0); }"))
    looping = gl_context.program(vertex_shader=vertex, fragment_shader=(
        "#version 330 core\nout vec4 c;\nuniform int n;\nvoid main() { vec4 s = vec4(0.0);\n"
        "for (int i = 0; i < n; ++i) s += sin(float(i) * gl_FragCoord) / (1.0 + cos(s)); c = s; }"))
    small, large = program_binary(gl_context, constant), program_binary(gl_context, looping)
    # llvmpipe (CI's Debian Mesa) offers one binary format, as Mesa's drivers do when built with
    # its shader cache; a driver that offers none gives None for both
    assert (small is None) == (large is None)
    if is_software(gl_context):
        assert small is not None, "llvmpipe offered no program binary (a Mesa built without its shader cache?)"
    if small is not None:
        assert 0 < len(small) < len(large)
    constant.release()
    looping.release()


def test_a_revision_is_read_from_git_and_a_bad_source_is_refused(tmp_path):
    [(name, commit)] = check_sources(["HEAD"])
    assert name == "HEAD" and len(commit) == 40
    [source] = extract_sources([(name, commit)], tmp_path)
    assert (source.folder / "groove_csg.glsl").is_file() and source.commit == commit
    with pytest.raises(ShaderSourceSpecError, match="no-such-revision.*not a revision"):
        check_sources(["no-such-revision"])
    (tmp_path / "empty").mkdir()
    with pytest.raises(ShaderSourceSpecError, match="lacks grooves.frag.glsl"):
        check_sources([str(tmp_path / "empty")])
    # names the tables use for other columns, and a source given twice, would take a column's place
    for specs, says in ((["here"], "this tree"), (["plain"], "plain shader"), (["HEAD", "HEAD"], "named twice")):
        with pytest.raises(ShaderSourceSpecError, match=says):
            check_sources(specs)


def test_the_shader_folder_is_restored_after_a_failure(tmp_path):
    from realtime import shaders

    before = shaders.SHADER_DIR
    with pytest.raises(RuntimeError):
        with shaders.sources_from(tmp_path):
            assert shaders.SHADER_DIR == tmp_path
            raise RuntimeError("inside")
    assert shaders.SHADER_DIR == before


def test_a_source_that_does_not_compile_here_is_named(gl_context, tmp_path):
    broken = _copy_of_the_shaders(tmp_path, "broken", lambda text: text.replace("void main() {", "void main() { oops;", 1))
    sources = extract_sources(check_sources([str(broken)]), tmp_path)
    with pytest.raises(ShaderSourceSpecError, match="broken.*does not build"):
        ab_scene(catalogue_scene("star8").with_resolution(32, 24), sources, 1, 0, 1, gl_context)


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "groovebench", "shader-ab", *args], cwd=ROOT, capture_output=True,
                          text=True, env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin", "HOME": str(Path.home())})


def test_cli_writes_the_tables_and_refuses_bad_sources_writing_nothing(tmp_path):
    same = _copy_of_the_shaders(tmp_path, "same")
    out = tmp_path / "ab"
    done = _cli(str(same), "--no-generated", "--scene", "scenes/catalogue/v_groove.toml", "--size", "32x24",
                "--frames", "1", "--warmup", "0", "--rounds", "1", "--out", str(out))
    assert done.returncode == 0, done.stderr
    data = json.loads((out / "shader_ab.json").read_text())
    assert [s["name"] for s in data["sources"]] == [str(same)]
    assert all(r["pixels_differing"][str(same)] == 0 for r in data["records"])
    page = (out / "shader_ab.md").read_text()
    assert "| v_groove |" in page and "Program binaries" in page
    assert "partial" not in page and data["scenes_done"] == data["scenes"] == 1
    assert not list(out.glob("*.partial.*"))  # written after each scene, gone once complete
    assert data["here"]["commit"] and len(data["here"]["sha256"]) == 64
    # a copy of the shaders hashes as this tree's: a folder timed can be matched to its revision
    assert data["sources"][0]["sha256"] == data["here"]["sha256"]
    assert f"(folder, sha256 {data['here']['sha256'][:12]})" in page
    broken = _copy_of_the_shaders(tmp_path, "broken", lambda text: text.replace("void main() {", "void main() { oops;", 1))
    for bad, says in (("no-such-revision", "not a revision"), (str(tmp_path), "lacks grooves.frag.glsl"),
                      (str(broken), "does not build")):
        refused = tmp_path / "refused"
        done = _cli(bad, "--no-generated", "--scene", "scenes/catalogue/v_groove.toml", "--size", "32x24",
                    "--out", str(refused))
        assert done.returncode == 2 and says in done.stderr, done.stderr
        assert not refused.exists()
