"""Where the time goes (groovebench/studies/time_profile.py): the stage variants of the groove
shader (TIME_STAGE) compute what their stage says and the full one is the deployed program; the
work counters (COUNT_WORK) agree with the packing and the geometry; the summaries' arithmetic;
the command. No speed threshold: speed never fails a test."""

from __future__ import annotations

import json

import numpy as np
import pytest

from groovebench.studies.costs import star_scene
from groovebench.studies.time_profile import (PARTS, STAGES, count_work, lockstep, met_bits, parts, popcount,
                                              prepare_stages, span_lockstep, stage_program_bytes, summarise,
                                              time_stages)
from tests.conftest import catalogue_scene

SIZE = (64, 48)


@pytest.fixture(scope="module")
def one_groove(gl_context):
    """star_1 of the cost curves: one isolated V groove through the plane's centre."""
    scene = star_scene(1, SIZE)
    return scene, prepare_stages(scene, gl_context)


@pytest.fixture(scope="module")
def shadowed(gl_context):
    """A deep slot under a low sun: grooves shadow part of the view."""
    scene = catalogue_scene("deep_slot").with_resolution(*SIZE)
    view = next(v for v in scene.views if v.name == "oblique")
    light = next(l for l in scene.lights if l.name == "low_sun")
    return scene, view, light, prepare_stages(scene, gl_context)


def _same(a, b) -> bool:
    return all(np.array_equal(getattr(a, k), getattr(b, k), equal_nan=True)
               for k in ("radiance", "hit", "position", "normal", "lit", "groove"))


@pytest.mark.parametrize("n", [1, 4, 16])
def test_cut_stages_draw_the_base_surface(gl_context, n):
    # Stages 1 and 2 keep their work live but shade the base surface: the plain shader's image.
    scene = star_scene(n, SIZE)
    programs = prepare_stages(scene, gl_context)
    view, light = scene.views[0], scene.lights[0]
    plain = programs["plain"].render(view, light)
    full = programs["full"].render(view, light)
    assert not _same(full, plain)  # the grooves are in view, so the comparison means something
    for stage in ("lookup", "first_pass"):
        assert _same(programs[stage].render(view, light), plain), stage
        assert programs[stage].render_deployed(view, light).shape == (SIZE[1], SIZE[0], 4)


def test_eye_ray_stage_is_the_full_shader_without_shadow_ray(shadowed):
    scene, view, light, programs = shadowed
    eye, full = programs["eye_ray"].render(view, light), programs["full"].render(view, light)
    for key in ("hit", "position", "normal", "groove"):
        assert np.array_equal(getattr(eye, key), getattr(full, key), equal_nan=True), key
    # no shadow ray: lit wherever the full shader is, and where the grooves shadow too
    assert np.all(eye.lit >= full.lit)
    assert np.sum(eye.lit & ~full.lit) > 0


@pytest.mark.parametrize("name", ["deep_slot", "lipped_scratch"])
def test_full_stage_is_the_deployed_program(gl_context, groove_shader, name):
    scene = catalogue_scene(name).with_resolution(*SIZE)
    programs = prepare_stages(scene, gl_context)
    default = groove_shader.prepare(scene)
    for view in scene.views:
        for light in scene.lights:
            assert np.array_equal(programs["full"].render_deployed(view, light), default.render_deployed(view, light))
            assert _same(programs["full"].render(view, light), default.render(view, light))
            assert np.array_equal(programs["plain"].render_deployed(view, light),
                                  default.plain.render_deployed(view, light))


def test_counting_program_leaves_normal_lit_and_groove_alone(shadowed):
    scene, view, light, programs = shadowed
    counted, full = programs["count"].render(view, light), programs["full"].render(view, light)
    for key in ("hit", "normal", "lit", "groove"):
        assert np.array_equal(getattr(counted, key), getattr(full, key)), key


def _pixel_cells(scene, programs, view, light) -> np.ndarray:
    """The elements packed in each pixel's cell: the plain shader's position is the base point."""
    base = programs["plain"].render(view, light).position
    packed = programs["full"].packed
    u, v = base[..., 0] / scene.surface.size[0] + 0.5, base[..., 1] / scene.surface.size[1] + 0.5
    nu, nv = packed.grid_res
    iu = np.clip(np.floor(u * nu), 0, nu - 1).astype(int)
    iv = np.clip(np.floor(v * nv), 0, nv - 1).astype(int)
    return packed.cell_counts[iv, iu]


def test_counters_of_one_v_groove(one_groove):
    scene, programs = one_groove
    view, light = scene.views[0], scene.lights[0]
    c = count_work(programs["count"], view, light)
    hit = c["hit"]
    assert hit.all()  # the plane fills the view
    expected = _pixel_cells(scene, programs, view, light)
    assert set(np.unique(expected)) == {0, 1}
    # elements in the cell: 1 in the groove's cells, 0 elsewhere
    assert np.array_equal(c["cell_elements"], expected.astype(np.float32))
    empty = expected == 0
    # on the flat base away from every groove: one pass (the base alone), nothing met, no span,
    # no light ray (its cell has nothing to shadow with)
    assert np.all(c["eye_passes"][empty] == 1)
    for name in ("elements_met", "eye_spans", "light_passes", "light_spans"):
        assert np.all(c[name][empty] == 0), name
    assert np.all(c["elements_met"] <= c["cell_elements"])
    # a V's two faces are internal (subtraction spans only): at most two spans a pass per element met
    assert np.all(c["eye_spans"] <= 2 * c["elements_met"] * c["eye_passes"])
    # where the groove is seen the eye ray met its element and formed its spans
    seen = programs["full"].render(view, light).groove >= 0
    assert seen.sum() > 0
    assert np.all(c["elements_met"][seen] == 1)
    assert np.all(c["eye_passes"][seen] >= 1)
    assert np.all(c["eye_spans"][seen] >= 1)


def test_counters_where_a_groove_casts_the_shadow(shadowed):
    scene, view, light, programs = shadowed
    c = count_work(programs["count"], view, light)
    eye, full = programs["eye_ray"].render(view, light), programs["full"].render(view, light)
    by_groove = eye.lit & ~full.lit  # shadowed by the light ray's search alone
    assert by_groove.sum() > 0
    assert np.all(c["light_passes"][by_groove] >= 1)
    assert np.all(c["light_spans"][by_groove] >= 1)
    assert np.all(c["cell_elements"][by_groove] >= 1)
    # counts are whole numbers
    for name in ("eye_passes", "light_passes", "elements_met", "eye_spans", "light_spans"):
        assert np.array_equal(c[name][c["hit"]], np.rint(c[name][c["hit"]])), name


def test_stage_times_are_positive_and_parts_add_up(one_groove):
    scene, programs = one_groove
    timed = time_stages(programs, scene.views[0], scene.lights[0], frames=1, warmup=0, rounds=2)
    assert set(timed["stage_ms"]) == set(STAGES) | {"walk"}
    assert all(ms > 0 for ms in timed["stage_ms"].values())
    assert timed["timing_method"] in ("gpu-timer-query", "wall-clock-finish")
    split = parts(timed["stage_ms"])
    assert [name for name, _, _ in PARTS] == list(split)
    assert sum(split.values()) == pytest.approx(timed["stage_ms"]["full"], rel=1e-12)


def test_each_stage_program_has_its_binary_size_and_the_groove_code_adds_to_it(one_groove):
    from realtime.gl import is_software

    scene, programs = one_groove
    sizes = stage_program_bytes(programs)
    assert list(sizes) == [*STAGES, "walk"]
    if is_software(programs["full"].harness.ctx):  # llvmpipe (CI) hands its binaries back
        assert all(isinstance(n, int) and n > 0 for n in sizes.values())
    if sizes["full"] is not None:
        # the groove code is more than the plain shader's, and the light ray's search adds to the eye ray's
        assert sizes["plain"] < sizes["lookup"] and sizes["eye_ray"] < sizes["full"]


def test_lockstep_of_a_known_image():
    # one 4x8 tile of ones with one pixel taking 5 eye passes; the second tile: no hit at all
    eye = np.ones((4, 16))
    eye[3, 7] = 5
    hit = np.zeros((4, 16), bool)
    hit[:, :8] = True
    counts = {"hit": hit, "eye_passes": eye, "light_passes": np.zeros((4, 16))}
    w = lockstep(counts)
    assert w["pixel_mean"] == pytest.approx((31 + 5) / 32)
    assert w["tile_max_mean"] == 5.0
    assert w["divergence"] == pytest.approx(5.0 / (36 / 32))
    # a size that is no whole number of tiles is padded with pixels that are no hit
    w = lockstep({k: v[:3, :7] for k, v in counts.items()})
    assert w["tile_max_mean"] == 1.0 and w["divergence"] == pytest.approx(1.0)


def test_met_bits_are_the_elements_met_by_place_in_the_cell_list(gl_context):
    # 64 grooves through one point: cells of up to 64 elements, so every bit of the three
    # channels (22, 22 and 20 bits) is used somewhere
    scene = star_scene(64, SIZE)
    programs = prepare_stages(scene, gl_context)
    view, light = scene.views[0], scene.lights[0]
    c = count_work(programs["count"], view, light)
    bits = met_bits(programs["count_bits"], view, light)
    hit = c["hit"]
    assert c["elements_met"][hit].max() == 64
    assert np.any((bits[hit] >> np.uint64(44)) != 0)  # the third channel's bits
    # as many bits as elements met, every one at a place the pixel's cell has
    assert np.array_equal(popcount(bits)[hit], c["elements_met"][hit].astype(int))
    places = c["cell_elements"][hit].astype(np.uint64)
    short = places < 64  # a shift by 64 is undefined; a full list has no place beyond it
    assert short.sum() > 0 and np.all((bits[hit][short] >> places[short]) == 0)
    # the bits program changes no output but the normal target it writes them in
    counted, full = programs["count_bits"].render(view, light), programs["full"].render(view, light)
    for key in ("hit", "lit", "groove"):
        assert np.array_equal(getattr(counted, key), getattr(full, key)), key


def test_popcount_of_known_words():
    words = np.array([[0, 1, 0xFFFFFFFFFFFFFFFF], [1 << 63, 0b1011, (1 << 40) | (1 << 3)]], dtype=np.uint64)
    assert popcount(words).tolist() == [[0, 1, 64], [1, 3, 2]]


def test_span_lockstep_of_a_known_image():
    # tile 1 (4x8, every pixel hit): pixel (r, c) met the place c % 4 only, so the tile's union is
    # 4 places, its most one element; tile 2: no hit, whatever its bits
    bits = np.zeros((4, 16), np.uint64)
    for r in range(4):
        for col in range(8):
            bits[r, col] = np.uint64(1) << np.uint64(col % 4)
    bits[0, 0] |= np.uint64(1 << 50)  # one pixel met a second element, at place 50
    bits[:, 8:] = np.uint64(0xFF)
    hit = np.zeros((4, 16), bool)
    hit[:, :8] = True
    w = span_lockstep({"hit": hit, "met_bits": bits})
    assert w["pixel_mean"] == pytest.approx(33 / 32)
    assert w["list_order"] == 5.0  # places 0-3 and 50
    assert w["own_order"] == 2.0
    # padding to whole tiles adds no hit and no bit
    w = span_lockstep({"hit": hit[:3, :7], "met_bits": bits[:3, :7]})
    assert w["list_order"] == 5.0 and w["own_order"] == 2.0
    assert span_lockstep({"hit": np.zeros((4, 8), bool), "met_bits": np.zeros((4, 8), np.uint64)})["own_order"] is None


def test_summarise_groups_and_percentiles():
    cell = np.array([[0, 1, 4, 4]], np.float32)
    counts = {"hit": np.array([[True, True, True, False]]), "cell_elements": cell,
              "eye_passes": np.array([[1, 2, 3, 9]], np.float32)}
    for name in ("light_passes", "elements_met", "eye_spans", "light_spans"):
        counts[name] = np.zeros_like(cell)
    s = summarise(counts, dense=4)
    assert [s[g]["pixels"] for g in ("hit", "cells >= 1", "cells >= 4")] == [3, 2, 1]
    assert s["hit"]["eye_passes"] == {"mean": 2.0, "p50": 2.0, "p95": pytest.approx(2.9), "max": 3.0}
    assert s["cells >= 4"]["eye_passes"]["max"] == 3.0  # the pixel that is no hit is left out


def test_profile_command(tmp_path):
    from groovebench.cli import main

    out = tmp_path / "profile"
    assert main(["profile", "--no-generated", str(tmp_path / "none.toml")]) == 2
    assert main(["profile", "--no-generated"]) == 2
    scene = catalogue_scene("v_groove")
    assert main(["profile", "--no-generated", str(scene.source), "--out", str(out), "--size", "64x48",
                 "--frames", "1", "--warmup", "0", "--rounds", "1"]) == 0
    data = json.loads((out / "time_profile.json").read_text())
    assert [r["view"] for r in data["records"]] == [v.name for v in scene.views]
    assert all(r["scene"] == scene.name and r["width"] == 64 for r in data["records"])
    md = (out / "time_profile.md").read_text()
    assert "## Frame by stage" in md and "## Work per pixel" in md and "## Reading" in md
    assert "partial" not in md and data["scenes_done"] == data["scenes"] == 1
    assert not list(out.glob("*.partial.*"))  # written after each scene, gone once complete
    assert "## Program binaries" in md and all(set(r["program_bytes"]) == {*STAGES, "walk"} for r in data["records"])
    assert "<svg" in (out / "time_profile.html").read_text()


def test_a_scene_that_cannot_be_packed_fails_the_run_before_anything_is_written(tmp_path):
    from groovebench.studies.time_profile import run_profile
    from realtime.packing import PackingError

    out = tmp_path / "profile"
    # 80 grooves through one point: its cell lists more than the shader's 64, found before any timing
    with pytest.raises(PackingError, match="80 elements"):
        run_profile([star_scene(1, SIZE), star_scene(80, SIZE)], out, SIZE, frames=1, warmup=0, rounds=1,
                    dense=4, command="test")
    assert not out.exists()


def test_a_report_written_mid_run_says_how_many_scenes_it_holds():
    from reports.table import partial_note

    assert partial_note(2, 9) and "2 of 9 scenes" in partial_note(2, 9)[0]
    assert partial_note(9, 9) == [] and partial_note(None, 9) == [] and partial_note(3, None) == []
