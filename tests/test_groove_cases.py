"""Crossings, ends and corners: order independence, and the errors for what cannot be built."""

from dataclasses import replace

import numpy as np
import pytest

from realtime.packing import MAX_CELL_ELEMENTS, PackingError, pack_scene
from scenes.loader import SceneError, load_scene
from tests.conftest import CATALOGUE, catalogue_scene


@pytest.mark.parametrize("name", ["star4", "protrude_dig_crossing", "depths_crossing", "fig7_intersected_end"])
def test_shader_result_does_not_depend_on_groove_order(gl, prepare, name):
    scene = catalogue_scene(name)
    order = np.random.default_rng(7).permutation(len(scene.grooves))
    if len(order) > 1 and (order == np.arange(len(order))).all():
        order = order[::-1]
    permuted = replace(scene, grooves=tuple(scene.grooves[i] for i in order))
    for view, light in [(v, lt) for v in scene.views for lt in scene.lights]:
        a, b = prepare(scene).render(view, light), prepare(permuted).render(view, light)
        differs = np.abs(a.radiance - b.radiance).max(axis=-1) > 1e-5 * a.radiance.max()
        assert differs.mean() <= 1e-4, f"{view.name}, {light.name}: {differs.sum()} pixels change with the groove order"
        # Groove labels follow the permutation: new index k is old index order[k].
        relabelled = np.where(b.groove >= 0, order[np.maximum(b.groove, 0)], -1)
        assert (relabelled != a.groove).mean() <= 1e-4


def _with_path(tmp_path, points, closed):
    text = (CATALOGUE / "v_groove.toml").read_text()
    text = text.replace("path = [[-0.1, 0.5], [1.1, 0.5]]", f"path = {points}\nclosed = {str(closed).lower()}")
    path = tmp_path / "case.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("points, closed", [
    pytest.param("[[0.4, 0.4], [0.6, 0.6], [0.6, 0.4], [0.4, 0.6]]", True, id="closed-figure-eight"),
    pytest.param("[[0.3, 0.5], [0.7, 0.5], [0.6, 0.7], [0.5, 0.3]]", False, id="open-path-crossing-itself"),
])
def test_self_crossing_path_is_rejected(tmp_path, points, closed):
    with pytest.raises(SceneError) as info:
        load_scene(_with_path(tmp_path, points, closed))
    assert info.value.field == "grooves[0].path"
    assert "crosses itself" in info.value.problem


def test_closed_path_touching_only_its_neighbours_is_accepted(tmp_path):
    scene = load_scene(_with_path(tmp_path, "[[0.4, 0.4], [0.6, 0.4], [0.6, 0.6], [0.4, 0.6]]", True))
    assert len(scene.grooves[0].path.points) == 4


def _star(n: int):
    scene = catalogue_scene("star8")
    base = scene.grooves[0]
    grooves = []
    for k in range(n):
        a = np.pi * k / n
        d = 0.3 * np.array([np.cos(a), np.sin(a)])
        grooves.append(replace(base, name=f"g{k}", path=replace(base.path, points=(tuple(0.5 - d), tuple(0.5 + d)))))
    return replace(scene, grooves=tuple(grooves))


def test_too_many_elements_in_a_cell_is_a_packing_error():
    with pytest.raises(PackingError, match=rf"lists {MAX_CELL_ELEMENTS + 1} elements .* at most {MAX_CELL_ELEMENTS}"):
        pack_scene(_star(MAX_CELL_ELEMENTS + 1))


def test_the_limit_itself_still_packs():
    assert pack_scene(_star(MAX_CELL_ELEMENTS)).max_cell_elements == MAX_CELL_ELEMENTS


@pytest.mark.parametrize("n", [40, MAX_CELL_ELEMENTS])
def test_cells_of_more_than_32_elements_render_on_the_height_oracle(gl, prepare, n):
    """Stars of 40 and 64 grooves through one point: the centre cells list more than 32 elements,
    so the shader's mask of the elements met uses its second word (bits 32-63, the lowest-bit
    turns' ``+ 32``). Every pixel's point lies on H and nothing of H stands between it and the eye,
    as for the catalogue's features, on views of the centre."""
    from tests.test_realtime import feature_views, off_the_first_hit

    scene = _star(n)
    assert pack_scene(scene).max_cell_elements > 32
    for cam in feature_views(scene):
        frame = prepare(scene).render(cam, scene.lights[0])
        _, bad = off_the_first_hit(scene, frame, cam)
        assert bad.size > 0
        assert bad.mean() <= 2e-3, f"star of {n}, {cam.name}: {bad.sum()} of {bad.size} pixels not on the first hit of H"


def test_dense_cell_scene_has_at_least_16_elements_in_a_cell():
    assert pack_scene(catalogue_scene("dense_cell")).max_cell_elements >= 16


@pytest.mark.parametrize("n", [1, 4, 16])
def test_cost_curve_star_puts_n_elements_in_the_centre_cell(n):
    from groovebench.studies.costs import star_scene

    packed = pack_scene(star_scene(n))
    nu, nv = packed.grid_res
    assert packed.cell_counts[nv // 2, nu // 2] == n


def test_cost_curves_write_their_report(gl, tmp_path):
    import json

    from groovebench.studies.costs import run_costs

    page = run_costs(tmp_path, frames=2, warmup=1, size=(64, 64), csg_budget_s=60.0, totals=(10, 100), per_cell=(1, 4))
    series = json.loads((tmp_path / "costs.json").read_text())
    assert [r["max_cell_elements"] for r in series["per_cell"]][:2] == [1, 4]
    assert series["total"][1]["memory_kb"] > series["total"][0]["memory_kb"]
    assert all(r["csg_build_s"] > 0 and r["frame_ms"] > 0 for r in series["per_cell"] + series["total"])
    text = page.read_text()
    assert text.count("<svg") == 8 and "random_100" in text
