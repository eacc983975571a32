"""Per-face materials (paper Fig. 11: facets of brick and of mortar): a profile face marked
"surface" is shaded with the base surface's material, by the shader and by the reference alike.

- the shader against analytic truth: a groove along u, seen across, is an extrusion, so each
  pixel's visible facet is the first crossing of its ray with the profile in the (v, h) plane;
  its radiance must be the Lambert value of that facet's material;
- the reference mesh: every triangle on a marked face carries the surface's material, the others
  the groove's;
- both renderers on a crossing of a lipped and a square groove with marked faces, judged by the
  catalogue's default bounds (scenes/tolerances.py);
- the scene hash (the reference cache's key) follows the marks, and an unmarked scene keeps its
  hash.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from scenes.camera import pixel_rays
from scenes.loader import load_scene
from tests.conftest import CATALOGUE, catalogue_scene

BRICK = (0.8, 0.3, 0.1)
MORTAR = (0.1, 0.3, 0.8)
V = [[-0.02, 0.0], [0.0, -0.015], [0.02, 0.0]]  # slopes 3/4: normals (0, +-0.6, 0.8)
SQUARE = [[-0.02, 0.0], [-0.02, -0.01], [0.02, -0.01], [0.02, 0.0]]


def analytic_scene(tmp_path, points, face_materials):
    """A 1 m plane of diffuse "brick" with one diffuse "mortar" groove along u at v = 0.5 (world
    y = 0, so the profile's d is world y and h is world z), seen across it from either side, each
    view under a sun shining along it, so walls facing the camera are lit. The groove ends 0.2 m
    either side of the views' target, far outside them: what they see is an extrusion."""
    text = f"""
name = "faces_analytic"
[surface]
type = "plane"
size = [1.0, 1.0]
height_scale = 1.0
material = "brick"
[grid]
resolution = [32, 32]
max_angle_deg = 85
[render]
resolution = [96, 72]
[materials.brick]
albedo = {list(BRICK)}
[materials.mortar]
albedo = {list(MORTAR)}
[profiles.p]
points = {points}
face_materials = {face_materials}
[[grooves]]
profile = "p"
material = "mortar"
path = [[0.3, 0.5], [0.7, 0.5]]
[[views]]
name = "south"
position = [0.0, -0.06, 0.1]
target = [0.0, 0.01, 0.0]
fov_deg = 30
[[views]]
name = "north"
position = [0.0, 0.06, 0.1]
target = [0.0, -0.01, 0.0]
fov_deg = 30
[[lights]]
name = "from_south"
type = "directional"
direction = [0.0, 0.6, -0.8]
irradiance = [2.0, 2.0, 2.0]
[[lights]]
name = "from_north"
type = "directional"
direction = [0.0, -0.6, -0.8]
irradiance = [2.0, 2.0, 2.0]
""".replace("'", '"')
    path = tmp_path / "faces_analytic.toml"
    path.write_text(text)
    return load_scene(path)


def _first_crossing(points, origins, directions):
    """Where 2-D rays (origins and directions (N, 2), in (y, z)) first cross the profile
    polyline, extended by the base surface on both sides: ``(t, segment, s)``, each (N,);
    segment 0 is the base left of the profile, ``j + 1`` profile face ``j``, the last the base
    right of it; ``s`` is the crossing's distance from the nearer end of its segment."""
    chain = [(-10.0, 0.0)] + [tuple(p) for p in points] + [(10.0, 0.0)]
    n = len(directions)
    best_t, best_seg, best_s = np.full(n, np.inf), np.full(n, -1), np.zeros(n)
    for k, (p, q) in enumerate(zip(chain, chain[1:])):
        edge = np.subtract(q, p)
        # origin + t dir = p + u edge, by Cramer's rule
        det = directions[:, 1] * edge[0] - directions[:, 0] * edge[1]
        rhs = np.subtract(p, origins)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (rhs[:, 1] * edge[0] - rhs[:, 0] * edge[1]) / det
            u = (directions[:, 0] * rhs[:, 1] - directions[:, 1] * rhs[:, 0]) / det
        ok = (det != 0) & (t > 0) & (u >= 0) & (u <= 1) & (t < best_t)
        best_t[ok], best_seg[ok] = t[ok], k
        best_s[ok] = (np.minimum(u, 1 - u) * np.hypot(*edge))[ok]
    return best_t, best_seg, best_s


def _segment_normals(points):
    """Unit world normals (segments, 3) of the chain's segments: (0, -dh, dd), facing up."""
    chain = [(-10.0, 0.0)] + [tuple(p) for p in points] + [(10.0, 0.0)]
    edges = np.diff(np.array(chain), axis=0)
    normals = np.stack([np.zeros(len(edges)), -edges[:, 1], edges[:, 0]], axis=-1)
    return normals / np.linalg.norm(normals, axis=-1, keepdims=True)


CASES = [
    pytest.param(V, ["surface", "groove"], id="v-first-face-surface"),
    pytest.param(V, ["groove", "surface"], id="v-second-face-surface"),
    pytest.param(SQUARE, ["surface", "groove", "groove"], id="square-left-wall-surface"),
    pytest.param(SQUARE, ["groove", "groove", "surface"], id="square-right-wall-surface"),
    pytest.param(SQUARE, ["groove", "surface", "groove"], id="square-bottom-surface"),
]


@pytest.mark.parametrize("points, face_materials", CASES)
def test_each_facet_has_the_lambert_value_of_its_own_material(gl, prepare, tmp_path, points, face_materials):
    scene = analytic_scene(tmp_path, points, face_materials)
    n_faces = len(points) - 1
    albedo_of = np.array([BRICK] + [BRICK if m == "surface" else MORTAR for m in face_materials] + [BRICK])
    checked = np.zeros(n_faces + 2, dtype=int)  # lit pixels compared, per chain segment
    for view, light in [("south", "from_south"), ("north", "from_north")]:
        cam, lamp = scene.view(view), scene.light(light)
        frame = prepare(scene).render(cam, lamp)
        origin, dirs = pixel_rays(cam)
        dirs = dirs.reshape(-1, 3)
        t, seg, s = _first_crossing(points, np.broadcast_to(origin[1:], (len(dirs), 2)), dirs[:, 1:])
        normals = _segment_normals(points)[seg]
        to_light = -np.asarray(lamp.direction)
        # Lit unless the way from the facet to the light crosses the profile again.
        start = origin[1:] + t[:, None] * dirs[:, 1:] + 1e-9 * normals[:, 1:]
        shadowed = np.isfinite(_first_crossing(points, start, np.broadcast_to(to_light[1:], start.shape))[0])
        lambert = albedo_of[seg] / np.pi * np.clip(normals @ to_light, 0.0, None)[:, None] * lamp.irradiance
        expected = np.where(shadowed[:, None], 0.0, lambert)
        got = frame.radiance.reshape(-1, 3)
        # Pixels whose crossing lies within 1e-5 of a facet edge may see either facet (float32).
        clear = np.isfinite(t) & (s > 1e-5)
        assert frame.hit.ravel()[clear].all()
        err = np.abs(got - expected)[clear].max(axis=-1) / expected.max()
        worst = int(np.argmax(err))
        assert err.max() < 1e-5, (f"{view}: pixel {np.flatnonzero(clear)[worst]} of segment {seg[clear][worst]}: "
                                  f"{got[clear][worst]}, expected {expected[clear][worst]}")
        checked += np.bincount(seg[clear & ~shadowed & (expected.max(axis=-1) > 0)], minlength=n_faces + 2)
    assert (checked[1:-1] >= 20).all(), f"lit pixels compared per profile face: {checked[1:-1].tolist()}"


@pytest.mark.parametrize("points, face_materials", CASES)
def test_reference_mesh_gives_marked_faces_the_surface_material(tmp_path, points, face_materials):
    """Each triangle of the groove is told apart by its groove-space normal (the profile's faces
    here all differ in normal), and must carry its face's material; the end caps, which no
    profile face makes, keep the groove's."""
    from reference.csg import grooved_mesh

    scene = analytic_scene(tmp_path, points, face_materials)
    mesh = grooved_mesh(scene)
    names = list(mesh.material_names)
    normals = mesh.face_normals("groove")
    faces = _segment_normals(points)[1:-1]
    mine = mesh.groove == 0
    seen = 0
    for j, m in enumerate(face_materials):
        on_face = mine & np.all(np.abs(normals - faces[j]) < 1e-9, axis=1)
        assert on_face.sum() >= 2, f"face {j} has no triangles"
        want = names.index("brick" if m == "surface" else "mortar")
        assert (mesh.material[on_face] == want).all(), f"face {j} ({m}): materials {np.unique(mesh.material[on_face])}"
        seen += on_face.sum()
    caps = mine & (np.abs(np.abs(normals[:, 0]) - 1) < 1e-9)
    assert seen + caps.sum() == mine.sum()
    assert caps.any() and (mesh.material[caps] == names.index("mortar")).all()
    assert (mesh.material[mesh.groove == -1] == names.index("brick")).all()


# The catalogue's X crossing of a lipped scratch and a square groove, with faces marked on both
# profiles, asymmetrically (so a left-right mix-up shows): the lipped groove's left lip and right
# slope into it, the square groove's left wall, which also cuts through the lips of the other.
MARKS = {"lipped": ["surface", "groove", "surface", "groove"], "square": ["surface", "groove", "groove"]}


@pytest.fixture(scope="module")
def marked_crossing(tmp_path_factory):
    text = (CATALOGUE / "crossing_x_profiles.toml").read_text()
    for name, marks in MARKS.items():
        head = f"[profiles.{name}]\n"
        at = text.index(head)
        end = text.index("\n", text.index("points =", at))
        text = text[:end] + f"\nface_materials = {marks}".replace("'", '"') + text[end:]
    path = tmp_path_factory.mktemp("faces") / "crossing_faces.toml"
    path.write_text(text.replace('name = "crossing_x_profiles"', 'name = "crossing_faces"'))
    scene = load_scene(path)
    assert {n: list(p.face_materials) for n, p in scene.profiles.items()} == MARKS
    assert not scene.tolerances, "judged by the default bounds, like the catalogue"
    return scene


@pytest.mark.parametrize("view", ["oblique", "grazing", "close"])
@pytest.mark.parametrize("light", ["key", "low_sun"])
def test_shader_agrees_with_the_reference_on_marked_faces(gl, prepare, report_dir, record_result,
                                                         marked_crossing, view, light):
    from groovebench.compare import Settings, compare_view
    from groovebench.judge import check_record

    scene = marked_crossing
    cam, lamp = scene.view(view), scene.light(light)
    settings = Settings(timing_frames=2, timing_warmup=1, timing_rounds=1, timing_budget_ms=0.0)
    record = compare_view(scene, prepare(scene), cam, lamp, settings, report_dir)
    record["failures"] = check_record(scene, record)
    record["passed"] = not record["failures"]
    record_result(record)
    assert not record["failures"], "\n".join(record["failures"])
    # The marks change what is seen: else agreement would say nothing about them.
    unmarked = prepare(catalogue_scene("crossing_x_profiles")).render(cam, lamp)
    marked = prepare(scene).render(cam, lamp)
    changed = np.abs(marked.radiance - unmarked.radiance).max(axis=-1) > 1e-3 * marked.radiance.max()
    assert changed.sum() >= 100, f"only {changed.sum()} pixels change with the marks"


def test_scene_hash_follows_the_face_materials(marked_crossing):
    from groovebench.refcache import scene_content_hash

    plain = catalogue_scene("crossing_x_profiles")
    marked = replace(marked_crossing, name=plain.name)
    assert scene_content_hash(marked) != scene_content_hash(plain)
    square = replace(marked.profiles["square"], face_materials=("groove", "groove", "surface"))
    other = replace(marked, profiles={**marked.profiles, "square": square})
    assert scene_content_hash(other) != scene_content_hash(marked)
    # Marking every face "groove" is the default itself: the same scene, the same hash.
    spelled_out = replace(plain, profiles={n: replace(p, face_materials=("groove",) * p.face_count)
                                           for n, p in plain.profiles.items()})
    assert scene_content_hash(spelled_out) == scene_content_hash(plain)
    unmarked = replace(plain, profiles={n: replace(p, face_materials=()) for n, p in plain.profiles.items()})
    assert scene_content_hash(unmarked) == scene_content_hash(plain)
