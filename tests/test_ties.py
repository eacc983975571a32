"""Ties decide materials (docs/geometry.md, "Ties"): where two grooves' coplanar surfaces overlap, the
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

import math
from pathlib import Path

import numpy as np
import pytest

from reference.csg import KIND_ADDITION, KIND_SUBTRACTION, grooved_mesh
from scenes.geometry import groove_elements
from scenes.loader import load_scene
from scenes.surfaces import Cylinder
from tests.conftest import CATALOGUE, catalogue_scene

ROOT = Path(__file__).resolve().parent.parent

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


def _containing(tri2d: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Index of the triangle (K, 3, 2) holding each point (P, 2), -1 for none."""
    a, b, c = tri2d[None, :, 0], tri2d[None, :, 1], tri2d[None, :, 2]
    p = points[:, None, :]

    def cross(o, q):
        return (q[..., 0] - o[..., 0]) * (p[..., 1] - o[..., 1]) - (q[..., 1] - o[..., 1]) * (p[..., 0] - o[..., 0])

    w = np.stack([cross(b, c), cross(c, a), cross(a, b)], axis=-1)
    inside = np.all(w >= 0, axis=-1) | np.all(w <= 0, axis=-1)
    return np.where(inside.any(axis=1), np.argmax(inside, axis=1), -1)


def _owners_at(mesh, candidates: np.ndarray, points: np.ndarray, basis: np.ndarray, origin=(0.0, 0.0, 0.0)):
    """The triangles among ``candidates`` (a mask) holding groove-space ``points`` (P, 3), all
    on one plane with 2-D coordinates ``(x - origin) @ basis`` (basis (3, 2)): an exact
    point-in-triangle test, so a triangle reaching past its owner's piece is caught wherever the
    points fall. Every point must be held by one."""
    idx = np.flatnonzero(candidates)
    tri2d = (mesh.groove_vertices[mesh.faces[idx]] - origin) @ basis
    at = _containing(tri2d, (points - origin) @ basis)
    assert (at >= 0).all(), f"{(at < 0).sum()} of {len(points)} points on no triangle"
    return idx[at]


XY = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])


def _region_points(scene, rng, n, h, inside):
    """``n`` random groove-space points at height ``h`` near the scene's centre for which
    ``inside(xy)`` holds."""
    xy = rng.uniform(0.48, 0.52, size=(200000, 2))
    xy = xy[inside(xy)][:n]
    assert len(xy) == n
    return np.column_stack([xy, np.full(n, h)])


def _crossing_owners(scene, mesh):
    """Owners of random points of the crossing's tie regions (the floors' overlap, the lip
    tops' overlaps) and of the second groove's lip tops away from the crossing."""
    tri, _, n = _triangles(mesh)
    rng = np.random.default_rng(3)
    d0 = lambda xy: np.abs(_d(scene, 0, xy))  # noqa: E731
    d1 = lambda xy: np.abs(_d(scene, 1, xy))  # noqa: E731
    lip = lambda d: (d > 0.0045 + 1e-6) & (d < 0.0055 - 1e-6)  # noqa: E731
    floor = _region_points(scene, rng, 300, -0.003, lambda xy: (d0(xy) < 0.0035 - 1e-6) & (d1(xy) < 0.0035 - 1e-6))
    lips = _region_points(scene, rng, 100, 0.001, lambda xy: lip(d0(xy)) & lip(d1(xy)))
    own_lips_1 = _region_points(scene, rng, 100, 0.001, lambda xy: lip(d1(xy)) & (d0(xy) > 0.0075))
    return [_owners_at(mesh, _flat_at(tri, n, h), pts, XY) for h, pts in
            ((-0.003, floor), (0.001, lips), (0.001, own_lips_1))]


def test_crossing_floor_and_lip_tops_take_the_lower_index(tmp_path):
    """tie_crossing: red groove 0 and blue groove 1 (its lip tops marked "surface") cross at
    equal depth. The floors' overlap is groove 0's red subtraction, the lip tops' overlap groove
    0's red addition; groove 1's own lip tops elsewhere are the base's material (the marks)."""
    scene = catalogue_scene("tie_crossing")
    mesh = grooved_mesh(scene)
    floor, lips, own_lips_1 = _crossing_owners(scene, mesh)
    red, base = _material(mesh, "red"), _material(mesh, "base")
    for region, kind in ((floor, KIND_SUBTRACTION), (lips, KIND_ADDITION)):
        assert (mesh.groove[region] == 0).all(), f"groove labels {np.unique(mesh.groove[region], return_counts=True)}"
        assert (mesh.material[region] == red).all(), f"materials {np.unique(mesh.material[region], return_counts=True)}"
        assert (mesh.kind[region] == kind).all()
    assert (mesh.groove[own_lips_1] == 1).all() and (mesh.material[own_lips_1] == base).all()

    # The same grooves in the other order: now the blue one is groove 0 and wins, marks and all.
    swapped = replace(scene, grooves=scene.grooves[::-1])
    mesh = grooved_mesh(swapped)
    floor, lips, _ = _crossing_owners(swapped, mesh)
    assert (mesh.groove[floor] == 0).all() and (mesh.groove[lips] == 0).all()
    assert (mesh.material[floor] == _material(mesh, "groove")).all()
    assert (mesh.material[lips] == _material(mesh, "base")).all()


def test_t_junction_floor_takes_the_lower_index():
    """tie_t_junction: the ending groove's floor, up to its cap on the through groove's centre
    line, overlaps the through groove's floor at the same depth; that piece is the through
    groove's (index 0), and the ending groove's floor outside the through groove its own."""
    scene = catalogue_scene("tie_t_junction")
    mesh = grooved_mesh(scene)
    tri, _, n = _triangles(mesh)
    (ending,) = [e for e in groove_elements(scene) if e.groove == 1]
    d_t = lambda xy: np.abs(_d(scene, 0, xy))  # noqa: E731
    d_e = lambda xy: np.abs(_d(scene, 1, xy))  # noqa: E731
    cap = lambda xy: xy @ ending.cap_end[:2] + ending.cap_end[2]  # noqa: E731
    rng = np.random.default_rng(4)
    tie = _region_points(scene, rng, 300, -0.003, lambda xy: (d_t(xy) < 0.004 - 1e-6) & (d_e(xy) < 0.004 - 1e-6)
                         & (cap(xy) > 1e-6))
    past_cap = _region_points(scene, rng, 100, -0.003, lambda xy: (d_t(xy) < 0.004 - 1e-6) & (cap(xy) < -1e-6))
    alone = _region_points(scene, rng, 100, -0.003, lambda xy: (d_t(xy) > 0.004 + 1e-6) & (d_e(xy) < 0.004 - 1e-6)
                           & (cap(xy) > 1e-6))
    floor = _flat_at(tri, n, -0.003)
    for points, want, material in ((tie, 0, "groove"), (past_cap, 0, "groove"), (alone, 1, "red")):
        at = _owners_at(mesh, floor, points, XY)
        assert (mesh.groove[at] == want).all(), f"labels {np.unique(mesh.groove[at], return_counts=True)}"
        assert (mesh.material[at] == _material(mesh, material)).all()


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


def _overlap_check(mesh, lo=0.4, hi=0.6):
    """Random points of the top surface (|d| < 0.007) and of both walls (d = +-0.0045, h in
    (-0.001, 0.001)) on the overlap u in (lo, hi) are groove 0's red; top points beyond it, u in
    (hi, hi + 0.2), groove 1's, with its marks (the base's material on its marked faces)."""
    tri, _, n = _triangles(mesh)
    rng = np.random.default_rng(5)
    m = 1e-4

    def top(u_lo, u_hi, count):
        pts = np.column_stack([rng.uniform(u_lo + m, u_hi - m, count), 0.5 + rng.uniform(-0.0069, 0.0069, count),
                               np.zeros(count)])
        return _owners_at(mesh, n[:, 2] > 1e-9, pts, XY)

    overlap = [top(lo, hi, 400)]
    for d in (-0.0045, 0.0045):
        on_wall = (np.abs(n[:, 2]) < 1e-9) & np.all(np.abs(tri[..., 1] - (0.5 + d)) <= TOL, axis=1)
        pts = np.column_stack([rng.uniform(lo + m, hi - m, 100), np.full(100, 0.5 + d),
                               rng.uniform(-0.001 + 1e-6, 0.001 - 1e-6, 100)])
        overlap.append(_owners_at(mesh, on_wall, pts, np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 1.0]])))
    overlap = np.concatenate(overlap)
    sloped = (np.abs(n[overlap, 2]) > 1e-9) & (np.abs(n[overlap, 2]) < 1 - 1e-9)
    assert sloped.sum() >= 20, "the sloped faces must be among the points"
    red = _material(mesh, "red")
    assert (mesh.groove[overlap] == 0).all(), f"labels {np.unique(mesh.groove[overlap], return_counts=True)}"
    assert (mesh.material[overlap] == red).all(), f"materials {np.unique(mesh.material[overlap], return_counts=True)}"
    beyond = top(hi, hi + 0.2, 400)
    assert (mesh.groove[beyond] == 1).all()
    assert set(np.unique(mesh.material[beyond])) == {_material(mesh, "base"), _material(mesh, "blue")}


def test_collinear_overlap_ties_on_every_face(tmp_path):
    _overlap_check(grooved_mesh(_scene(tmp_path, OVERLAP)))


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
    tri, _, n = _triangles(mesh)
    rng = np.random.default_rng(6)
    d0 = lambda xy: np.abs(xy[:, 1] - 0.5)  # noqa: E731
    d1 = lambda xy: np.abs(xy[:, 0] - 0.5)  # noqa: E731
    tie = _region_points(scene, rng, 100, 0.001, lambda xy: (d0(xy) > 0.0045 + 1e-6) & (d0(xy) < 0.0055 - 1e-6)
                         & (d1(xy) < 0.004 - 1e-6))
    floor = _region_points(scene, rng, 100, -0.003, lambda xy: (d0(xy) < 0.0025 - 1e-6) & (d1(xy) < 0.004 - 1e-6))
    tie = _owners_at(mesh, _flat_at(tri, n, 0.001), tie, XY)
    floor = _owners_at(mesh, _flat_at(tri, n, -0.003), floor, XY)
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
    _overlap_check(grooved_mesh(tiled), lo=0.9, hi=1.1)
    plane = _scene(tmp_path, OVERLAP)
    cylinder = replace(plane, surface=Cylinder(base_center=(0.0, 0.0, -0.5), radius=0.5, length=1.0,
                                               height_scale=1.0, material="base"))
    _overlap_check(grooved_mesh(cylinder))
    on_mesh = mesh_scene(plane, plane_mesh_file(tmp_path, plane.surface))
    _overlap_check(grooved_mesh(on_mesh))


@pytest.mark.parametrize("name", ["tie_crossing", "tie_t_junction"])
@pytest.mark.parametrize("view", ["oblique", "close"])
def test_shader_agrees_with_the_reference_on_ties(gl, prepare, report_dir, record_result, name, view):
    """Both renderers at 64 x 48 within the catalogue's default bounds, and the tie pixels
    agree: the lower index's material in both (before the reference followed the rule, the
    crossing's floor alone took rel_rmse to 1e-2)."""
    from groovebench.compare import Settings, compare_view
    from groovebench.judge import check_record

    scene = catalogue_scene(name).with_resolution(64, 48)
    cam = scene.view(view)
    settings = Settings(size=(64, 48), timing_frames=1, timing_warmup=0, timing_rounds=1, timing_budget_ms=0.0)
    for lamp in scene.lights:
        record = compare_view(scene, prepare(scene), cam, lamp, settings, report_dir)
        record["failures"] = check_record(scene, record)
        record_result(record)
        assert not record["failures"], "\n".join(record["failures"])


def test_groove_surface_distance_is_the_distance_to_the_profile():
    """Analytic: a V of half-width 0.004 and depth 0.003 along u at v = 0.5 (catalogue v_groove):
    a point on its face is at distance 0 from it, a point 1e-6 above the face at 1e-6 times the
    face's cosine, a wall's distance is horizontal, the base's is |h|, a groove whose caps do not
    hold the point is at infinity."""
    from scenes.geometry import groove_surface_distance

    scene = load_scene(ROOT / "scenes" / "catalogue" / "v_groove.toml")
    slope = 0.003 / 0.004
    on_face = [0.5, 0.5 - 0.002, -0.003 + 0.002 * slope]  # d = +-0.002 (the sign of d is the line's)
    points = np.array([on_face, [0.5, 0.5 - 0.002, -0.003 + 0.002 * slope + 1e-6], [0.5, 0.7, 0.0], [0.5, 0.7, 2e-6]])
    d = groove_surface_distance(scene, points, np.array([0, 0, -1, -1]))
    cos = 1 / math.hypot(1, slope)
    assert d[0] == pytest.approx(0.0, abs=1e-15)
    assert d[1] == pytest.approx(1e-6 * cos, rel=1e-6)
    assert d[2] == 0.0 and d[3] == pytest.approx(2e-6)


def test_a_near_tie_is_judged_either_way_and_an_exact_tie_by_the_rule(gl, prepare):
    """catalogue near_collinear: two V grooves 1e-7 apart. The truth labels the deeper face's groove,
    the shader (float32) the lower index: on 308 of 6,912 pixels at 96 x 72 the labels differ, and
    both grooves' surfaces pass within 1e-5 of the point seen, so the judge accepts either there
    (before, groove agreement failed: 0.955). tie_crossing's exact ties stay the rule's: no pixel is
    excused there."""
    from dataclasses import replace as _replace

    from groovebench.compare import Settings, reference_frame
    from groovebench.judge import near_tie_labels

    for name, excused_any in (("near_collinear", True), ("tie_crossing", False)):
        scene = load_scene(ROOT / "scenes" / "catalogue" / f"{name}.toml")
        view = _replace(scene.views[0], resolution=(96, 72))
        light = scene.lights[0]
        ref = reference_frame(scene, view, light, Settings(size=(96, 72)))
        rt = prepare(scene).render(view, light)
        points = scene.surface.to_groove(np.nan_to_num(ref.position))
        mask = ref.hit & rt.hit
        excused = near_tie_labels(scene, ref, points, rt, mask)
        differ = mask & (rt.groove != ref.groove)
        if excused_any:
            assert differ.sum() > 100 and (excused == differ).all(), (differ.sum(), excused.sum())
        else:
            assert not excused.any(), excused.sum()
