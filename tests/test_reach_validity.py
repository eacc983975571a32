"""Reach, judged pixels and validity (issue 10, items 2 and 4).

- the reach is the rays' travel in groove units, ``tan(angle) k / s_min([dP/dx dP/dy])``, on every
  surface kind: analytic values on a plane with ``height_scale`` and tiles, a sphere (where the
  Jacobian varies and vanishes at the poles) and a mesh;
- a 0.02-high ridge on a plane of size 1 with ``height_scale = 4`` under a 70-degree sun: with the
  reach in groove units the shader lost the ridge's cast shadow (91 % shadow agreement at 80 x 60,
  ``within_validity`` still true); the same scene with the grid's angle below the light's must say
  ``within_validity = false``, measured per pixel from the packing's reach;
- a comparison with no pixel to judge writes a failing record saying why, and the run goes on;
- a deep slot seen from 70 degrees keeps most of its pixels (a global margin of the whole reach
  from every edge left none: ``mask: selects no pixels``).
"""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from groovebench.compare import Settings, compare_view
from groovebench.judge import check_record
from groovebench.judge import judge_pixels
from realtime.packing import pack_scene
from scenes.camera import base_points
from scenes.geometry import MAX_REACH, cell_reach, reach_depth, reach_radius, travel_per_height
from scenes.loader import load_scene
from scenes.mesh_surface import MeshSurface
from scenes.surfaces import Cylinder
from tests.conftest import CATALOGUE, catalogue_paths
from tests.test_mesh_surface import grid, write_obj

ROOT = CATALOGUE.parent.parent
SUN_70 = (0.0, math.sin(math.radians(70)), -math.cos(math.radians(70)))
SUN_30 = (0.0, math.sin(math.radians(30)), -math.cos(math.radians(30)))
#: Few frames: these tests judge images, not speed.
FAST = Settings(timing_frames=2, timing_warmup=1, timing_rounds=1, timing_budget_ms=0.0)


def plane_scene(tmp_path, name, *, height_scale=1.0, size=(1.0, 1.0), tiles=(1, 1), max_angle=75.0,
                points=((-0.01, 0.0), (-0.005, 0.02), (0.005, 0.02), (0.01, 0.0)), groove_v=0.45,
                camera=((0.0, -0.25, 1.2), (0.0, 0.05, 0.0), 30.0), sun=SUN_70, resolution=(48, 36),
                thickness=0.05):
    """A plane with one groove along u at ``v = groove_v`` (default: the issue's 0.02-high ridge),
    one view and one sun; ``thickness``: the reference slab's, below the deepest groove."""
    (position, target, fov) = camera
    text = f"""
name = "{name}"
[surface]
type = "plane"
size = [{size[0]}, {size[1]}]
height_scale = {height_scale}
tiles = [{tiles[0]}, {tiles[1]}]
thickness = {thickness}
material = "base"
[grid]
resolution = [32, 32]
max_angle_deg = {max_angle}
[render]
resolution = [{resolution[0]}, {resolution[1]}]
[materials.base]
albedo = [0.55, 0.5, 0.45]
specular = [0.3, 0.3, 0.3]
roughness = 0.35
[materials.groove]
albedo = [0.25, 0.3, 0.6]
specular = [0.5, 0.5, 0.5]
roughness = 0.2
[profiles.p]
points = {json.dumps([list(p) for p in points])}
[[grooves]]
name = "g"
profile = "p"
material = "groove"
path = [[-0.1, {groove_v}], [1.1, {groove_v}]]
[[views]]
name = "view"
position = {json.dumps(list(position))}
target = {json.dumps(list(target))}
fov_deg = {fov}
[[lights]]
name = "sun"
type = "directional"
direction = {json.dumps(list(sun))}
irradiance = [2.0, 2.0, 2.0]
"""
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return load_scene(path)


# -- the reach in groove units, every surface kind ----------------------------------------------

def test_travel_on_a_plane_follows_height_scale_size_and_tiles(tmp_path):
    """Plane 1 x 2 m, two tiles along u, k = 4: dP/dx = 0.5 m, dP/dy = 2 m per groove unit, so a
    ray at angle theta moves up to 4 tan(theta) / 0.5 = 8 tan(theta) groove units per unit height
    (along x), and along y at most 4 tan(theta) / 2 = 2 tan(theta)."""
    scene = plane_scene(tmp_path, "scaled", height_scale=4.0, size=(1.0, 2.0), tiles=(2, 1), max_angle=40.0)
    uv = np.random.default_rng(1).uniform(0, 1, (50, 2))
    tan = math.tan(math.radians(40))
    np.testing.assert_allclose(travel_per_height(scene.surface, uv, tan),
                               np.broadcast_to([8 * tan, 8 * tan, 2 * tan], (50, 3)), rtol=1e-12)
    eye, light = reach_depth(scene)
    assert (eye, light) == (0.02, 0.02)
    expected = tan * 0.04 * np.array([8, 8, 2])
    np.testing.assert_allclose(cell_reach(scene), np.broadcast_to(expected, (32, 32, 3)), rtol=1e-12)
    assert pack_scene(scene).reach == pytest.approx(expected[0], rel=1e-12)


def test_catalogue_reach_is_unchanged():
    """On the catalogue's planes of size 1, k = 1 and one tile a groove unit of height is a groove
    unit across: every cell's reach is the formula's with travel 1, bit for bit (height_scale_ridge,
    k = 4, is the catalogue's case where it is not: tested above through its shadow)."""
    for path in catalogue_paths():
        scene = load_scene(path)
        s = scene.surface
        if (s.height_scale, tuple(s.size), tuple(s.tiles)) != (1.0, (1.0, 1.0), (1, 1)):
            continue
        assert np.all(pack_scene(scene).cell_reach == reach_radius(scene)), scene.name  # all three


def test_sphere_cells_reach_by_the_pole_side_corner():
    """Figure 10's sphere with two tiles around (k = pi R): dP/dx = pi R sin(pi v), dP/dy = pi R,
    so the travel is 1 / sin(pi v) (along x), 1 along y: each row's reach is the formula's times
    that at the row's edge nearer the pole (the cell's largest), capped at ``MAX_REACH`` where the
    pole's row makes it unbounded; along y it is the formula's away from the poles."""
    scene = load_scene(ROOT / "scenes" / "paper" / "fig10_bottom_left.toml")
    nu, nv = scene.grid.resolution
    reach = cell_reach(scene)
    np.testing.assert_allclose(reach, np.broadcast_to(reach[:, :1], reach.shape), rtol=1e-12)  # rings alike
    # along y the formula's, but on the pole's rows, where J itself degenerates (dP/dx = 0)
    np.testing.assert_allclose(reach[1:-1, :, 2], reach_radius(scene), rtol=1e-12)
    assert np.all(reach[[0, -1], :, 2] >= reach_radius(scene) * (1 - 1e-12))
    edges = np.arange(nv + 1) / nv
    nearer_pole = np.where(edges[:-1] + edges[1:] < 1, edges[:-1], edges[1:])
    with np.errstate(divide="ignore"):
        expected = np.minimum(reach_radius(scene, 1 / np.abs(np.sin(math.pi * nearer_pole))), MAX_REACH)
    for k in (0, 1):
        np.testing.assert_allclose(reach[:, 0, k], expected, rtol=1e-9)
    assert reach[0, 0, 0] == reach[-1, 0, 0] == MAX_REACH


def test_travel_on_a_cylinder_is_its_shorter_axis():
    """A cylinder of radius 0.1 m and length 0.3 m, tiles 3 x 1, k = 0.05: dP/dx = 2 pi 0.1 / 3 =
    0.209 m, dP/dy = 0.3 m per groove unit: the travel is 0.05 tan(theta) / 0.209 everywhere,
    along y 0.05 tan(theta) / 0.3."""
    cylinder = Cylinder(base_center=(0.0, 0.0, 0.0), radius=0.1, length=0.3, height_scale=0.05,
                        material="base", tiles=(3, 1))
    uv = np.random.default_rng(2).uniform(0, 1, (50, 2))
    x = 0.05 * 2.0 / (2 * math.pi * 0.1 / 3)
    np.testing.assert_allclose(travel_per_height(cylinder, uv, 2.0), np.broadcast_to([x, x, 0.05 * 2.0 / 0.3], (50, 3)),
                               rtol=1e-12)


def test_mesh_cells_reach_as_the_plane_it_is(tmp_path):
    """A plane 0.5 x 1 m given as a mesh (k = 1): travel 2 tan(theta) everywhere (along x; tan(theta)
    along y), as the built-in plane of the same size."""
    plane = plane_scene(tmp_path, "half", size=(0.5, 1.0), max_angle=60.0)
    uv, faces = grid(5, 5)
    file = write_obj(tmp_path / "half.obj", plane.surface.frame(uv)[0], uv, faces)
    s = plane.surface
    mesh = replace(plane, surface=MeshSurface.load(file, s.height_scale, s.material, s.tiles, s.thickness))
    expected = np.broadcast_to(math.tan(math.radians(60)) * 0.04 * np.array([2, 2, 1]), (32, 32, 3))
    np.testing.assert_allclose(cell_reach(plane), expected, rtol=1e-12)
    np.testing.assert_allclose(cell_reach(mesh), expected, rtol=1e-9)


# -- validity, measured per pixel from the packing's reach ---------------------------------------

@pytest.mark.parametrize("path", catalogue_paths(), ids=lambda p: p.stem)
def test_catalogue_views_are_within_validity(path):
    scene = load_scene(path).with_resolution(80, 60)
    packed = pack_scene(scene)
    for view in scene.views:
        base = base_points(scene.surface, view)
        for light in scene.lights:
            judged = judge_pixels(scene, view, light, base, packed.cell_reach)
            assert judged.mask.all(), "the catalogue's views see none of the plane's edges"
            assert judged.valid.all(), (view.name, light.name)
            # the rays' travel is below the reach, not equal to it: within validity by a margin
            # that the grazing views nearly use up (their top rows at up to 84 deg of 85)
            assert np.all(judged.travel <= packed.cell_reach.max()), (view.name, light.name)


def test_ridge_with_height_scale_4_keeps_its_shadow(gl, prepare, tmp_path):
    """The issue's case: a 0.02-high ridge is 0.08 m high in the world and its shadow under a
    70-degree sun 0.22 groove units long; a reach in groove units (tan 75 deg x 0.04 = 0.149) cut it
    off (shadow agreement 0.912, rel_rmse 0.318 at 80 x 60). With the reach times k / |dP/du| = 4
    (0.597) both sides agree."""
    scene = plane_scene(tmp_path, "ridge_k4", height_scale=4.0)
    prepared = prepare(scene)
    assert prepared.facts["reach"] == pytest.approx(math.tan(math.radians(75)) * 0.04 * 4, rel=1e-12)
    record = compare_view(scene, prepared, scene.views[0], scene.lights[0], FAST, tmp_path / "out")
    assert record["within_validity"] is True and record["validity_fraction"] == 1.0
    assert record["shadow_agreement"] >= scene.tolerance("shadow_agreement").value
    assert check_record(scene, record) == []


def test_ridge_beyond_the_grids_angle_is_not_within_validity(gl, prepare, tmp_path):
    """The same ridge with grid.max_angle_deg = 50: each cell's reach (tan 50 deg x 0.04 x 4 =
    0.191) is shorter than the light ray's travel alone (tan 70 deg x 0.02 x 4 = 0.220), on every
    pixel: the record must say so, and the shadow agreement shows why it matters."""
    scene = plane_scene(tmp_path, "ridge_k4_50", height_scale=4.0, max_angle=50.0)
    record = compare_view(scene, prepare(scene), scene.views[0], scene.lights[0], FAST, tmp_path / "out")
    assert record["within_validity"] is False
    assert record["validity_fraction"] == 0.0
    assert record["shadow_agreement"] < scene.tolerance("shadow_agreement").value


# -- judged pixels ------------------------------------------------------------------------------

def _slot_at_70(tmp_path, resolution=(48, 36)):
    """A slot 0.02 wide and 0.1 deep along u across the middle of a 1 m plane, seen from 70 deg
    (0.94 m away, 20 deg field of view: base points from v = 0.16 to 0.99) under a 30-deg sun. Its
    reach at 75 deg is tan 75 deg x 0.2 = 0.746 groove units: more than half the plane."""
    a = math.radians(70)
    return plane_scene(tmp_path, "deep_slot", points=((-0.01, 0.0), (-0.01, -0.1), (0.01, -0.1), (0.01, 0.0)),
                       groove_v=0.5, camera=((0.0, -math.sin(a), math.cos(a)), (0.0, 0.0, 0.0), 20.0),
                       sun=SUN_30, resolution=resolution, thickness=0.15)


def test_deep_slot_at_70_degrees_keeps_most_pixels(gl, prepare, tmp_path):
    """A margin of the whole reach from every edge left no pixel of this view (the comparison died
    with 'mask: selects no pixels'); judged per pixel, every pixel whose own rays (0.27 groove
    units along the view through the slot's depth, 0.06 towards the sun) stay on the plane is
    kept: at 160 x 120, 12320 of the 16000 pixels that see the plane (77 %; 73 % at 48 x 36)."""
    scene = _slot_at_70(tmp_path)
    record = compare_view(scene, prepare(scene), scene.views[0], scene.lights[0], FAST, tmp_path / "out")
    hit = base_points(scene.surface, scene.views[0])[1]
    assert record["judged_pixels"] >= 0.7 * hit.sum()
    assert record["within_validity"] is True
    assert record["facet_agreement"] is not None and record["rel_rmse"] is not None


def test_rays_that_leave_the_plane_leave_no_pixel_to_judge(tmp_path):
    """A slot 0.25 deep (the loader's MAX_RELIEF) seen from 80 degrees (field of view 5 deg): every
    eye ray crosses at least 0.25 tan 77.5 deg = 1.13 groove units of the band, more than the
    plane: nothing is judged, and the reason says so."""
    a = math.radians(80)
    scene = plane_scene(tmp_path, "too_deep", points=((-0.01, 0.0), (-0.01, -0.25), (0.01, -0.25), (0.01, 0.0)),
                        groove_v=0.5, camera=((0.0, -math.sin(a), math.cos(a)), (0.0, 0.0, 0.0), 5.0),
                        sun=SUN_30, max_angle=40.0, thickness=0.3)
    view = scene.views[0]
    judged = judge_pixels(scene, view, scene.lights[0], base_points(scene.surface, view), pack_scene(scene).cell_reach)
    assert not judged.mask.any() and judged.validity_fraction is None
    assert judged.reason.startswith("no pixel's eye and light rays stay clear of the surface's edges")


def test_nothing_to_judge_fails_with_a_reason_and_the_run_goes_on(gl, tmp_path, capsys):
    """``groovebench compare`` on a scene whose camera sees none of the plane, then one that does:
    the first gets a failing record saying why (metrics null), the second is compared, the report
    and the table are written, and the exit status is 1."""
    from groovebench.cli import main
    from reports.results import read_results

    away = plane_scene(tmp_path, "looks_away", camera=((0.0, 0.0, 1.0), (0.0, 0.3, 2.0), 30.0))
    seen = plane_scene(tmp_path, "looks_at", camera=((0.0, -0.3, 1.0), (0.0, 0.0, 0.0), 30.0))
    out = tmp_path / "out"
    status = main(["compare", str(away.source), str(seen.source), "--size", "16x12", "--frames", "1", "--out", str(out)])
    assert status == 1
    first, second = read_results(out / "results.json")
    assert first["scene"] == "looks_away" and first["passed"] is False
    assert first["failures"] == ["no judged pixels: the camera sees none of the surface"]
    assert first["judged_pixels"] == 0 and first["rel_rmse"] is None and first["shadow_agreement"] is None
    assert first["within_validity"] is None
    assert second["scene"] == "looks_at" and second["judged_pixels"] > 0
    assert second["rel_rmse"] is not None and second["shadow_agreement"] is not None
    assert "no judged pixels: the camera sees none of the surface" in (out / "index.html").read_text()
    assert "looks_at" in capsys.readouterr().out
