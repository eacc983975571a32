"""Ties decide materials (DESIGN.md, "Ties"): where two grooves' coplanar surfaces overlap, the
subtraction beats the addition, the base beats additions, and the lowest groove index wins among
equals, for the groove label and the material alike, in both renderers.

- the reference mesh, analytically: every triangle of a tie region (found by geometry: on the
  coplanar faces of both grooves) carries the winner's groove, kind and material, on the
  catalogue's tie scenes, with the grooves' order swapped, on an overlap of two collinear
  grooves (sloped faces, vertical walls, lip tops: every face ties), on a subtraction's floor
  coplanar with another groove's lip top, and on a tiled plane, a cylinder and a mesh surface;
- shader against reference on the catalogue's tie scenes at a small size (radiance and groove
  agreement, the catalogue's default bounds).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from reference.csg import KIND_ADDITION, KIND_SUBTRACTION, grooved_mesh
from scenes.geometry import groove_elements
from scenes.loader import load_scene
from scenes.surfaces import Cylinder
from tests.conftest import CATALOGUE, catalogue_scene

TOL = 1e-9


def _triangles(mesh):
    tri = mesh.groove_vertices[mesh.faces]
    return tri, tri.mean(axis=1), mesh.face_normals("groove")


def _d(scene, groove: int, xy: np.ndarray) -> np.ndarray:
    """Signed distance (groove units) of points from groove ``groove``'s (one-segment) centre line."""
    (e,) = [e for e in groove_elements(scene) if e.groove == groove]
    a, b, c = e.line
    return xy @ (a, b) + c


def _flat_at(tri, normals, h):
    """Triangles lying flat (facing up) at height ``h``."""
    return np.all(np.abs(tri[..., 2] - h) <= TOL, axis=1) & (normals[:, 2] > 1 - 1e-12)


def _material(mesh, name):
    return list(mesh.material_names).index(name)


def _crossing_regions(scene, mesh):
    tri, c, n = _triangles(mesh)
    d0, d1 = np.abs(_d(scene, 0, c[:, :2])), np.abs(_d(scene, 1, c[:, :2]))
    floor = _flat_at(tri, n, -0.003) & (d0 < 0.0035) & (d1 < 0.0035)
    lips = _flat_at(tri, n, 0.001) & (d0 > 0.0045) & (d0 < 0.0055) & (d1 > 0.0045) & (d1 < 0.0055)
    own_lips_1 = _flat_at(tri, n, 0.001) & (d1 > 0.0045) & (d1 < 0.0055) & (d0 > 0.0075)
    return floor, lips, own_lips_1


def test_crossing_floor_and_lip_tops_take_the_lower_index(tmp_path):
    """tie_crossing: red groove 0 and blue groove 1 (its lip tops marked "surface") cross at
    equal depth. The floors' overlap is groove 0's red subtraction, the lip tops' overlap groove
    0's red addition; groove 1's own lip tops elsewhere are the base's material (the marks)."""
    scene = catalogue_scene("tie_crossing")
    mesh = grooved_mesh(scene)
    floor, lips, own_lips_1 = _crossing_regions(scene, mesh)
    assert floor.sum() >= 2 and lips.sum() >= 8 and own_lips_1.sum() >= 8
    red, base = _material(mesh, "red"), _material(mesh, "base")
    for region, kind in ((floor, KIND_SUBTRACTION), (lips, KIND_ADDITION)):
        assert (mesh.groove[region] == 0).all(), f"groove labels {np.unique(mesh.groove[region], return_counts=True)}"
        assert (mesh.material[region] == red).all(), f"materials {np.unique(mesh.material[region], return_counts=True)}"
        assert (mesh.kind[region] == kind).all()
    assert (mesh.groove[own_lips_1] == 1).all() and (mesh.material[own_lips_1] == base).all()

    # The same grooves in the other order: now the blue one is groove 0 and wins, marks and all.
    swapped = replace(scene, grooves=scene.grooves[::-1])
    mesh = grooved_mesh(swapped)
    floor, lips, _ = _crossing_regions(swapped, mesh)
    assert (mesh.groove[floor | lips] == 0).all()
    assert (mesh.material[floor] == _material(mesh, "groove")).all()
    assert (mesh.material[lips] == _material(mesh, "base")).all()


def test_t_junction_floor_takes_the_lower_index():
    """tie_t_junction: the ending groove's floor, up to its cap on the through groove's centre
    line, overlaps the through groove's floor at the same depth; that piece is the through
    groove's (index 0), and the ending groove's floor outside the through groove its own."""
    scene = catalogue_scene("tie_t_junction")
    mesh = grooved_mesh(scene)
    tri, c, n = _triangles(mesh)
    floor = _flat_at(tri, n, -0.003)
    d_through, d_ending = np.abs(_d(scene, 0, c[:, :2])), np.abs(_d(scene, 1, c[:, :2]))
    (ending,) = [e for e in groove_elements(scene) if e.groove == 1]
    before_cap = c[:, :2] @ ending.cap_end[:2] + ending.cap_end[2] > 0
    tie = floor & (d_through < 0.004) & (d_ending < 0.004) & before_cap
    alone = floor & (d_through > 0.004) & (d_ending < 0.004)
    assert tie.sum() >= 2 and alone.sum() >= 2
    assert (mesh.groove[tie] == 0).all() and (mesh.material[tie] == _material(mesh, "groove")).all()
    assert (mesh.groove[alone] == 1).all() and (mesh.material[alone] == _material(mesh, "red")).all()


# Lips with flat tops, vertical walls below them, sloped faces down to a flat floor: two
# collinear grooves overlapping on u in [0.4, 0.6] tie on every face of the profile.
STEPPED = [[-0.007, 0.0], [-0.0055, 0.001], [-0.0045, 0.001], [-0.0045, -0.001], [-0.0025, -0.003],
           [0.0025, -0.003], [0.0045, -0.001], [0.0045, 0.001], [0.0055, 0.001], [0.007, 0.0]]
STEPPED_MARKS = ["surface", "groove", "surface", "groove", "surface", "groove", "groove", "groove", "surface"]
# A groove whose internal range stands above the base: its floor at h = 0.001 is a subtraction's
# bottom (and its own addition's top) at the height of the stepped profile's lip tops.
RAISED = [[-0.006, 0.0], [-0.005, 0.003], [-0.004, 0.001], [0.004, 0.001], [0.005, 0.003], [0.006, 0.0]]


def _scene(tmp_path, grooves: str, surface: str = 'type = "plane"\nsize = [1.0, 1.0]\nheight_scale = 1.0',
           name="ties", extra=""):
    text = f"""
name = "{name}"
[surface]
{surface}
material = "base"
{extra}
[materials.base]
albedo = [0.5, 0.5, 0.5]
[materials.red]
albedo = [0.6, 0.1, 0.1]
[materials.blue]
albedo = [0.1, 0.1, 0.6]
[profiles.stepped]
points = {STEPPED}
[profiles.stepped_marked]
points = {STEPPED}
face_materials = {STEPPED_MARKS}
[profiles.raised]
points = {RAISED}
{grooves}
[[views]]
name = "top"
position = [0.0, -0.2, 1.0]
target = [0.0, 0.0, 0.0]
[[lights]]
name = "sun"
type = "directional"
direction = [0.0, 0.0, -1.0]
irradiance = [1.0, 1.0, 1.0]
""".replace("'", '"')
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return load_scene(path)


OVERLAP = """
[[grooves]]
profile = "stepped"
material = "red"
path = [[0.2, 0.5], [0.6, 0.5]]
[[grooves]]
profile = "stepped_marked"
material = "blue"
path = [[0.4, 0.5], [0.8, 0.5]]
"""


def _overlap_check(scene, mesh, lo=0.4, hi=0.6, period=1.0):
    """Every groove triangle (|d| <= 0.007, not on the base) of the overlap u in (lo, hi) is
    groove 0's red; those beyond it, u in (hi, hi + 0.2), groove 1's, with its marks."""
    tri, c, n = _triangles(mesh)
    u = np.mod(c[:, 0], period)
    d = c[:, 1] - 0.5
    on_base = _flat_at(tri, n, 0.0)
    inner = (np.abs(d) < 0.007) & ~on_base & (n[:, 2] > -0.5)  # the top surface, not the slab's bottom
    overlap = inner & (u > lo + 1e-6) & (u < hi - 1e-6)
    beyond = inner & (u > hi + 1e-6) & (u < hi + 0.2 - 1e-6)
    walls = overlap & (np.abs(n[:, 2]) < 1e-9)
    sloped = overlap & (np.abs(n[:, 2]) > 1e-9) & (np.abs(n[:, 2]) < 1 - 1e-9)
    assert walls.sum() >= 4 and sloped.sum() >= 4 and beyond.sum() >= 20
    red = _material(mesh, "red")
    assert (mesh.groove[overlap] == 0).all(), f"labels {np.unique(mesh.groove[overlap], return_counts=True)}"
    assert (mesh.material[overlap] == red).all(), f"materials {np.unique(mesh.material[overlap], return_counts=True)}"
    assert (mesh.groove[beyond] == 1).all()
    # Beyond the overlap the marks hold: the faces marked "surface" carry the base's material.
    base, blue = _material(mesh, "base"), _material(mesh, "blue")
    assert set(np.unique(mesh.material[beyond])) == {base, blue}


def test_collinear_overlap_ties_on_every_face(tmp_path):
    scene = _scene(tmp_path, OVERLAP)
    _overlap_check(scene, grooved_mesh(scene))


def test_subtraction_beats_a_lower_index_addition(tmp_path):
    """The raised groove (index 1) crosses the stepped one (index 0): where its floor at
    h = 0.001 meets the stepped lips' tops, the surface is the raised groove's subtraction,
    not the lower-index addition; where it crosses the stepped floor, the stepped one's."""
    grooves = """
[[grooves]]
profile = "stepped"
material = "red"
path = [[0.2, 0.5], [0.8, 0.5]]
[[grooves]]
profile = "raised"
material = "blue"
path = [[0.5, 0.2], [0.5, 0.8]]
"""
    scene = _scene(tmp_path, grooves)
    mesh = grooved_mesh(scene)
    tri, c, n = _triangles(mesh)
    d0, d1 = np.abs(c[:, 1] - 0.5), np.abs(c[:, 0] - 0.5)
    tie = _flat_at(tri, n, 0.001) & (d0 > 0.0045) & (d0 < 0.0055) & (d1 < 0.004)
    floor = _flat_at(tri, n, -0.003) & (d0 < 0.0025) & (d1 < 0.004)
    assert tie.sum() >= 2 and floor.sum() >= 2
    assert (mesh.groove[tie] == 1).all() and (mesh.kind[tie] == KIND_SUBTRACTION).all()
    assert (mesh.material[tie] == _material(mesh, "blue")).all()
    assert (mesh.groove[floor] == 0).all() and (mesh.material[floor] == _material(mesh, "red")).all()


def test_ties_on_a_tiled_plane_a_cylinder_and_a_mesh(tmp_path):
    """The overlap on other surfaces: labels are decided in groove space, before the warp, and
    a tile's copies tie like the pattern's own elements (the overlap here straddles u = 1 of a
    2 x 1 tiling: groove 0 runs past its tile's edge into the next)."""
    from tests.test_mesh_surface import mesh_scene, plane_mesh_file

    tiled = _scene(tmp_path, OVERLAP.replace("[0.2, 0.5], [0.6, 0.5]", "[0.7, 0.5], [1.1, 0.5]")
                   .replace("[0.4, 0.5], [0.8, 0.5]", "[0.9, 0.5], [1.3, 0.5]"),
                   surface='type = "plane"\nsize = [2.0, 1.0]\nheight_scale = 1.0\ntiles = [2, 1]', name="tiled")
    # groove space is (2u, v): the overlap u in [0.9, 1.1] of the pattern repeats at 0.9 + k
    _overlap_check(tiled, grooved_mesh(tiled), lo=0.9, hi=1.1, period=2.0)
    plane = _scene(tmp_path, OVERLAP)
    cylinder = replace(plane, surface=Cylinder(base_center=(0.0, 0.0, -0.5), radius=0.5, length=1.0,
                                               height_scale=1.0, material="base"))
    _overlap_check(cylinder, grooved_mesh(cylinder))
    on_mesh = mesh_scene(plane, plane_mesh_file(tmp_path, plane.surface))
    _overlap_check(on_mesh, grooved_mesh(on_mesh))


@pytest.mark.parametrize("name", ["tie_crossing", "tie_t_junction"])
@pytest.mark.parametrize("view", ["oblique", "close"])
def test_shader_agrees_with_the_reference_on_ties(gl, prepare, report_dir, record_result, name, view):
    """Both renderers at 64 x 48 within the catalogue's default bounds, and the tie pixels
    agree: the lower index's material in both (before the reference followed the rule, the
    crossing's floor alone took rel_rmse to 1e-2)."""
    from groovebench.compare import Settings, check_record, compare_view

    scene = catalogue_scene(name).with_resolution(64, 48)
    cam = scene.view(view)
    settings = Settings(size=(64, 48), timing_frames=1, timing_warmup=0, timing_rounds=1, timing_budget_ms=0.0)
    for lamp in scene.lights:
        record = compare_view(scene, prepare(scene), cam, lamp, settings, report_dir)
        record["failures"] = check_record(scene, record)
        record_result(record)
        assert not record["failures"], "\n".join(record["failures"])
