"""A triangle mesh with uv as the grooved surface: its frame against the built-in plane's, its
loading errors, the reference mesh built on it, and both renderers on a plane given as a mesh
(issue 4: the same numbers as the built-in plane within 1e-4)."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from groovebench.refcache import scene_content_hash
from scenes import load_scene
from scenes.loader import SceneError
from scenes.mesh_surface import MeshError, MeshSurface
from tests.conftest import CATALOGUE, catalogue_scene


def write_obj(path: Path, positions, uv=None, faces=(), normals=None) -> Path:
    """An OBJ with one uv (and normal) per vertex, faces 0-based as given."""
    def rows(tag, values):
        return [tag + " " + " ".join(f"{x:.17g}" for x in row) for row in np.asarray(values, dtype=float)]

    lines = rows("v", positions)
    if uv is not None:
        lines += rows("vt", uv)
    if normals is not None:
        lines += rows("vn", normals)
    for f in np.asarray(faces) + 1:
        if uv is None:
            lines.append("f " + " ".join(str(i) for i in f))
        elif normals is None:
            lines.append("f " + " ".join(f"{i}/{i}" for i in f))
        else:
            lines.append("f " + " ".join(f"{i}/{i}/{i}" for i in f))
    path.write_text("\n".join(lines) + "\n")
    return path


def grid(nu: int, nv: int):
    """``(uv (V, 2), faces (F, 3))``: a regular grid over [0, 1]^2, each cell cut along the same
    diagonal as the built-in plane's two triangles (from (0, 0) to (1, 1))."""
    u, v = np.meshgrid(np.linspace(0, 1, nu), np.linspace(0, 1, nv))
    uv = np.stack([u.ravel(), v.ravel()], -1)
    idx = np.arange(nu * nv).reshape(nv, nu)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]
    return uv, np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])


def plane_positions(plane, uv):
    """The built-in plane's ``P(u, v)`` (``Plane.frame``: origin + u axis_u + v axis_v)."""
    return plane.frame(uv)[0]


def plane_mesh_file(tmp_path: Path, plane, n: int = 4) -> Path:
    uv, faces = grid(n, n)
    return write_obj(tmp_path / "plane.obj", plane_positions(plane, uv), uv, faces)


def mesh_scene(scene, file: Path):
    s = scene.surface
    return replace(scene, surface=MeshSurface.load(file, s.height_scale, s.material, s.tiles, s.thickness))


# -- the surface interface ----------------------------------------------------------------------

def test_mesh_of_a_plane_has_the_planes_frame(tmp_path):
    plane = catalogue_scene("star4").surface
    mesh = mesh_scene(catalogue_scene("star4"), plane_mesh_file(tmp_path, plane)).surface
    uv = np.random.default_rng(0).uniform(0, 1, (2000, 2))
    for a, b in zip(mesh.frame(uv), plane.frame(uv)):
        np.testing.assert_allclose(a, b, atol=1e-14)
    xyh = np.column_stack([uv, np.random.default_rng(1).uniform(-0.01, 0.01, len(uv))])
    np.testing.assert_allclose(mesh.to_world(xyh), plane.to_world(xyh), atol=1e-14)
    np.testing.assert_allclose(mesh.to_groove(plane.to_world(xyh)), xyh, atol=1e-12)
    np.testing.assert_allclose(mesh.jacobian_at(uv), plane.jacobian_at(uv), atol=1e-14)
    origin = np.array([0.05, -0.12, 0.18])
    dirs = plane.frame(uv)[0] - origin
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    (uv_m, hit_m), (uv_p, hit_p) = mesh.intersect(origin, dirs), plane.intersect(origin, dirs)
    assert hit_m.all() and hit_p.all()
    np.testing.assert_allclose(uv_m, uv_p, atol=1e-12)
    tess = mesh.tessellate()
    np.testing.assert_allclose(tess["dpdu"], np.broadcast_to(plane.axis_u, tess["dpdu"].shape), atol=1e-14)
    np.testing.assert_allclose(tess["normal"], np.broadcast_to(plane.normal, tess["normal"].shape))
    assert mesh.wraps == (False, False) and mesh.piecewise_affine
    assert len(mesh.fold_edges()) == 0, "a planar grid has no folds: every inner edge is one affine piece"


def test_mesh_of_a_plane_meets_the_plane_on_the_whole_surface_interface(tmp_path):
    """``scenes.parametric.Surface``: a flat mesh of the whole unit square answers every question
    as the plane does; each member of the protocol exists on both."""
    from scenes.parametric import Surface

    plane = catalogue_scene("star4").surface
    mesh = mesh_scene(catalogue_scene("star4"), plane_mesh_file(tmp_path, plane)).surface
    members = {name for name in vars(Surface) if not name.startswith("_")} | set(Surface.__annotations__)
    for surface in (plane, mesh):
        assert not [m for m in members if not hasattr(surface, m)]
    uv = np.random.default_rng(2).uniform(0, 1, (2000, 2))
    np.testing.assert_allclose(mesh.shader_jacobian(uv), plane.shader_jacobian(uv), atol=1e-14)
    assert mesh.covers_unit_square() and plane.covers_unit_square()
    assert mesh.bend_radius == plane.bend_radius == math.inf
    margin = 0.3  # groove units; the uv stay 1e-9 off the thresholds so rounding decides none
    edge = np.minimum(uv, 1 - uv) * np.asarray(plane.tiles)
    uv = uv[np.abs(edge - margin).min(axis=-1) > 1e-9]
    inside = plane.interior(uv, margin)
    assert inside.any() and not inside.all()
    np.testing.assert_array_equal(mesh.interior(uv, margin), inside)
    point = (uv * np.asarray(plane.tiles))[:, None, :]
    clearance = np.full(len(uv), margin)
    np.testing.assert_array_equal(mesh.holds_hull(uv, point, clearance), plane.holds_hull(uv, point, clearance))
    np.testing.assert_array_equal(inside, (edge[np.abs(edge - margin).min(axis=-1) > 1e-9] >= margin).all(axis=-1))


def test_frame_interpolates_vertex_normals_and_extends_past_the_chart(tmp_path):
    """Barycentric interpolation of the vertex normals inside a triangle; off the chart the
    nearest triangle's affine map goes on, as a plane's does."""
    uv = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    n = np.array([[0.0, 0.0, 1.0], [0.6, 0.0, 0.8], [0.0, 0.6, 0.8]])
    mesh = MeshSurface("tri", 1.0, "base", positions=np.column_stack([uv, [0, 0, 0]]), uv=uv, normals=n,
                       faces=np.array([[0, 1, 2]]))
    p, du, dv, normal = mesh.frame(np.array([[0.25, 0.25], [1.0, 1.0]]))
    expected = 0.5 * n[0] + 0.25 * n[1] + 0.25 * n[2]
    np.testing.assert_allclose(normal[0], expected / np.linalg.norm(expected))
    np.testing.assert_allclose(p[1], [1.0, 1.0, 0.0])
    np.testing.assert_allclose(du, [[1, 0, 0], [1, 0, 0]])
    assert not mesh.piecewise_affine


def test_triangles_wound_clockwise_in_uv_are_turned(tmp_path):
    """Counter-clockwise in uv is the side the rasteriser draws and the slab's +h: a file wound
    the other way (normals along +z all the same) gives the same surface."""
    plane = catalogue_scene("star4").surface
    uv, faces = grid(4, 4)
    file = write_obj(tmp_path / "cw.obj", plane_positions(plane, uv), uv, faces[:, ::-1],
                     normals=np.tile([0.0, 0.0, 1.0], (len(uv), 1)))
    mesh = MeshSurface.load(file, 1.0, "base")
    t = mesh.uv[mesh.faces]
    area = (t[:, 1, 0] - t[:, 0, 0]) * (t[:, 2, 1] - t[:, 0, 1]) - (t[:, 2, 0] - t[:, 0, 0]) * (t[:, 1, 1] - t[:, 0, 1])
    assert (area > 0).all()
    q = np.random.default_rng(5).uniform(0, 1, (100, 2))
    np.testing.assert_allclose(mesh.frame(q)[0], plane.frame(q)[0], atol=1e-14)


def test_equal_meshes_are_equal_and_a_changed_file_changes_the_keys(tmp_path):
    scene = catalogue_scene("star4")
    file = plane_mesh_file(tmp_path, scene.surface)
    a, b = mesh_scene(scene, file), mesh_scene(scene, file)
    assert a.surface == b.surface and hash(a.surface) == hash(b.surface)
    assert scene_content_hash(a) == scene_content_hash(b)
    uv, faces = grid(4, 4)
    bumped = plane_positions(scene.surface, uv)
    bumped[5, 2] += 1e-3
    write_obj(file, bumped, uv, faces)
    c = mesh_scene(scene, file)
    assert c.surface != a.surface and c.surface.digest != a.surface.digest
    assert scene_content_hash(c) != scene_content_hash(a)
    # the same mesh under another name (a scene moved with its mesh) is the same content
    other = tmp_path / "moved"
    other.mkdir()
    moved = mesh_scene(scene, plane_mesh_file(other, scene.surface))
    assert moved.surface == a.surface and scene_content_hash(moved) == scene_content_hash(a)


# -- the scene file and its errors --------------------------------------------------------------

MESH_SURFACE = """[surface]
type = "mesh"
file = "plane.obj"
height_scale = 1.0
material = "base"
"""


def star4_with(surface_text: str) -> str:
    text = (CATALOGUE / "star4.toml").read_text()
    start = text.index("[surface]")
    stop = text.index("[grid]")
    return text[:start] + surface_text + "\n" + text[stop:]


def test_loader_reads_a_mesh_file_beside_the_scene(tmp_path):
    plane = catalogue_scene("star4").surface
    folder = tmp_path / "scene"
    folder.mkdir()
    plane_mesh_file(folder, plane)
    (folder / "mesh.toml").write_text(star4_with(MESH_SURFACE))
    scene = load_scene(folder / "mesh.toml")
    assert scene.surface.kind == "mesh" and Path(scene.surface.file) == folder / "plane.obj"
    assert scene.surface.faces.shape == (18, 3)


BAD_HEIGHT = [pytest.param("0.0", "must lie in (0, inf], got 0", id="zero"),
              pytest.param("-1.0", "must lie in (0, inf], got -1", id="negative")]


@pytest.mark.parametrize("value, problem", BAD_HEIGHT)
def test_mesh_height_scale_must_be_positive(tmp_path, value, problem):
    plane_mesh_file(tmp_path, catalogue_scene("star4").surface)
    path = tmp_path / "mesh.toml"
    path.write_text(star4_with(MESH_SURFACE.replace("height_scale = 1.0", f"height_scale = {value}")))
    with pytest.raises(SceneError) as info:
        load_scene(path)
    assert (info.value.field, info.value.problem) == ("surface.height_scale", problem)


def _square(uv=None, positions=None):
    uv = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]) if uv is None else np.asarray(uv)
    positions = np.column_stack([uv, np.zeros(len(uv))]) if positions is None else positions
    return positions, uv, np.array([[0, 1, 2], [0, 2, 3]])


def _bad_mesh(kind: str, path: Path) -> Path:
    if kind == "missing":
        return path
    if kind == "garbage":
        path.write_text("not a mesh\n")
        return path
    if kind == "no-uv":
        p, _, f = _square()
        return write_obj(path, p, None, f)
    if kind == "zero-area-space":
        p, uv, f = _square()
        p[1] = [0.5, 0.5, 0.0]  # on the diagonal: triangle 0 collapses in space, not in uv
        return write_obj(path, p, uv, f)
    if kind == "zero-area-uv":
        p, uv, f = _square()
        uv = uv.copy()
        uv[1] = [0.5, 0.5]
        return write_obj(path, p, uv, f)
    if kind == "uv-outside":
        p, uv, f = _square()
        return write_obj(path, p, uv * 1.5 - 0.25, f)
    if kind == "uv-overlap":
        # two separate triangles in space whose uv triangles overlap
        p = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [0, 1, 1.0]])
        uv = np.array([[0, 0], [0.8, 0], [0, 0.8], [0.2, 0.2], [1, 0.2], [0.2, 1.0]])
        return write_obj(path, p, uv, np.array([[0, 1, 2], [3, 4, 5]]))
    if kind == "normals-against-uv":
        p, uv, f = _square()
        return write_obj(path, p, uv, f, normals=np.tile([0.0, 0.0, -1.0], (4, 1)))
    if kind == "torn":
        # two triangles meeting in uv along the diagonal but not in space
        p = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 0, 0.1], [1, 1, 0.1], [0, 1, 0.1]])
        uv = np.array([[0, 0], [1, 0], [1, 1], [0, 0], [1, 1], [0, 1.0]])
        return write_obj(path, p, uv, np.array([[0, 1, 2], [3, 4, 5]]))
    raise AssertionError(kind)


BAD_MESHES = [
    ("missing", "no such file"),
    ("garbage", "has no triangles (not a mesh trimesh can read?)"),
    ("no-uv", "has no texture coordinates (uv): they are the surface's (u, v)"),
    ("zero-area-space", "triangle 0: zero area in space (degenerate)"),
    ("zero-area-uv", "triangle 0: zero area in uv (degenerate)"),
    ("uv-outside", "vertex 0: uv (-0.25, -0.25) outside [0, 1]^2 (the chart must lie in the unit square)"),
    ("uv-overlap", "uv triangles 0 and 1 overlap: the chart must map each uv to one point"),
    ("normals-against-uv", "triangle 0: its vertex normals point against dP/du x dP/dv (the uv chart is "
                           "mirrored there relative to the normals, or a normal points inwards)"),
    ("torn", "vertices 0 and 3 share uv (0, 0) but not their positions: the grooved surface would tear "
             "along that edge (join them, or split the uv chart there)"),
]


@pytest.mark.parametrize("kind, problem", BAD_MESHES, ids=[k for k, _ in BAD_MESHES])
def test_bad_mesh_file_names_scene_field_mesh_and_problem(tmp_path, kind, problem):
    mesh_file = _bad_mesh(kind, tmp_path / "plane.obj")
    path = tmp_path / "mesh.toml"
    path.write_text(star4_with(MESH_SURFACE))
    with pytest.raises(SceneError) as info:
        load_scene(path)
    assert info.value.field == "surface.file"
    assert info.value.problem == f"{mesh_file}: {problem}"


def test_mesh_error_names_the_file(tmp_path):
    with pytest.raises(MeshError, match=r"^nowhere\.obj: no such file$"):
        MeshSurface.load("nowhere.obj", 1.0, "base")
    broken = tmp_path / "broken.ply"
    broken.write_bytes(b"\x00\x01 not a ply header at all")
    with pytest.raises(MeshError) as info:
        MeshSurface.load(broken, 1.0, "base")
    assert str(info.value).startswith(f"{broken}: not a readable mesh (")


# -- the reference mesh on a mesh surface -------------------------------------------------------

def _watertight(mesh):
    import trimesh

    from reference.csg import to_trimesh

    by_index = to_trimesh(mesh, "world")
    merged = trimesh.Trimesh(vertices=mesh.vertices, faces=mesh.faces, process=True)
    return by_index.is_watertight and by_index.is_winding_consistent and merged.is_watertight and by_index.volume > 0


def bent_mesh(tmp_path: Path, angle_deg: float = 20.0, columns: int = 6, rows: int = 6) -> Path:
    """Two planar panels, each 0.5 x 1 m, meeting at the fold u = 0.5 (x = 0) at ``angle_deg``:
    the second slopes down; uv is arc length (isometric). Vertex normals: each panel's own,
    their bisector on the fold."""
    uv, faces = grid(columns + 1, rows + 1)
    a = math.radians(angle_deg)
    s = uv[:, 0] - 0.5
    x = np.where(s <= 0, s, s * math.cos(a))
    z = np.where(s <= 0, 0.0, -s * math.sin(a))
    positions = np.column_stack([x, uv[:, 1] - 0.5, z])
    n_b = np.array([math.sin(a), 0.0, math.cos(a)])
    normals = np.where((s > 1e-12)[:, None], n_b, [0.0, 0.0, 1.0])
    fold = np.abs(s) <= 1e-12
    bisector = (n_b + [0, 0, 1]) / np.linalg.norm(n_b + [0, 0, 1])
    normals[fold] = bisector
    return write_obj(tmp_path / "bent.obj", positions, uv, faces, normals)


def _affine_pieces(surface) -> np.ndarray:
    """Per base triangle, the index of its affine piece: triangles joined across inner edges
    that are no fold (``fold_edges``) are one piece."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    edges, owners = surface.chart_edges
    uv, _ = surface.chart
    folds = {tuple(map(tuple, np.round(e, 12))) for e in surface.fold_edges()}
    joined = [(a, b) for e, (a, b) in zip(edges, owners)
              if b >= 0 and tuple(map(tuple, np.round(uv[e], 12))) not in folds]
    a, b = np.array(joined).T
    graph = coo_matrix((np.ones(len(a)), (a, b)), shape=(len(surface.faces),) * 2)
    return connected_components(graph, directed=False)[1]


def test_reference_on_a_bent_mesh_is_watertight_and_kinks_at_the_fold(tmp_path):
    """The CSG solid split at the fold and warped vertex by vertex stays closed, and every top
    vertex lies on the true surface: ``P + k H N`` read back through ``to_groove``."""
    from reference.csg import grooved_mesh
    from scenes.geometry import height_field

    scene = mesh_scene(catalogue_scene("star4"), bent_mesh(tmp_path))
    # the fold (P kinks), and the columns either side where N starts to turn (N kinks): six
    # edges each; the cells' diagonals are inside one affine piece of both
    assert len(scene.surface.fold_edges()) == 18
    mesh = grooved_mesh(scene)
    assert _watertight(mesh)
    # No face straddles a fold: its corners (nudged towards its centroid, off the fold lines
    # they may lie on) lie in the affine piece of its centroid.
    piece = _affine_pieces(scene.surface)
    tri = mesh.groove_vertices[mesh.faces][:, :, :2]
    centroid = tri.mean(axis=1, keepdims=True)
    corner_piece = piece[scene.surface.locate(tri + 1e-6 * (centroid - tri))[0]]
    assert (corner_piece == piece[scene.surface.locate(centroid[:, 0])[0]][:, None]).all(), "a face straddles a fold"
    xyh = scene.surface.to_groove(mesh.vertices)
    np.testing.assert_allclose(xyh[:, :2], mesh.groove_vertices[:, :2], atol=1e-9)
    on_top = mesh.groove_vertices[:, 2] >= scene.h_min - 1e-9
    inner = on_top & np.all((xyh[:, :2] > 1e-6) & (xyh[:, :2] < 1 - 1e-6), axis=1)
    assert np.abs(xyh[:, 2] - mesh.groove_vertices[:, 2]).max() < 1e-9
    # on a vertical wall H jumps: a vertex there lies between H's values just either side
    # (2e-7: manifold3d's placement of boolean vertices, as in tests/test_curved.py)
    around = [height_field(scene, xyh[inner, :2] + o) for o in ((0, 0), (1e-7, 0), (-1e-7, 0), (0, 1e-7), (0, -1e-7))]
    h = xyh[inner, 2]
    assert inner.sum() > 1000
    assert np.all(h >= np.min(around, 0) - 2e-7) and np.all(h <= np.max(around, 0) + 2e-7)


def _holed(centroid):
    """A 3 x 3 grid without its middle cell, one corner cell only half there."""
    keep = ~np.all((centroid > 1 / 3) & (centroid < 2 / 3), axis=1)
    return keep & (~np.all(centroid > [2 / 3, 2 / 3], axis=1) | (centroid[:, 1] > centroid[:, 0]))


def _islands(centroid):
    """Two separate blocks: the bottom-left cell and the top row."""
    return np.all(centroid < 1 / 3, axis=1) | (centroid[:, 1] > 2 / 3)


@pytest.mark.parametrize("chart", [_holed, _islands], ids=["hole", "islands"])
def test_reference_on_a_partial_chart_is_cropped_to_it(tmp_path, chart):
    """A chart that leaves out part of the unit square: the solid ends at the chart's edge,
    closed, with no vertex off the chart and nothing where the chart is not."""
    from reference.csg import grooved_mesh

    uv, faces = grid(4, 4)
    keep = chart(uv[faces].mean(axis=1))
    scene = catalogue_scene("star4")
    file = write_obj(tmp_path / "partial.obj", plane_positions(scene.surface, uv), uv, faces[keep])
    scene = mesh_scene(scene, file)
    assert not scene.surface.covers_unit_square()
    mesh = grooved_mesh(scene)
    assert _watertight(mesh)
    xy = mesh.groove_vertices[:, :2]
    _, w = scene.surface.locate(xy)
    assert w.min() >= -1e-9, "a vertex lies off the chart"
    _, w = scene.surface.locate(mesh.groove_vertices[mesh.faces].mean(axis=1)[:, :2])
    assert w.min() >= -1e-9, "a face lies where the chart is not"


def test_tiled_plane_as_a_mesh_builds_the_planes_reference_mesh(tmp_path):
    """Tiles repeat the pattern over the mesh's chart as over the plane's: the same solid."""
    from reference.csg import grooved_mesh

    base = catalogue_scene("star4")
    plane_scene = replace(base, surface=replace(base.surface, tiles=(2, 3)))
    scene = mesh_scene(plane_scene, plane_mesh_file(tmp_path, plane_scene.surface))
    a, b = grooved_mesh(plane_scene), grooved_mesh(scene)
    assert (a.faces == b.faces).all()
    np.testing.assert_allclose(b.vertices, a.vertices, atol=1e-14)


@pytest.mark.parametrize("suffix", ["ply", "glb"])
def test_ply_and_gltf_give_the_surface_of_the_obj(tmp_path, suffix):
    """The same mesh written by trimesh as PLY or glTF (float32, uv and normals) reads back as
    the same surface (to float32 rounding), normals from the file."""
    import trimesh

    file = bent_mesh(tmp_path)
    obj = MeshSurface.load(file, 1.0, "base")
    loaded = trimesh.load_scene(file, process=False)
    mesh = next(iter(loaded.geometry.values()))
    other = tmp_path / f"bent.{suffix}"
    mesh.export(other, **({"include_normals": True} if suffix == "glb" else {"include_attributes": True}))
    surface = MeshSurface.load(other, 1.0, "base")
    uv = np.random.default_rng(2).uniform(0, 1, (500, 2))
    for a, b in zip(surface.frame(uv), obj.frame(uv)):
        np.testing.assert_allclose(a, b, atol=1e-6)
    np.testing.assert_allclose(surface.normals[surface.faces], obj.normals[obj.faces], atol=1e-6)


# -- both renderers: a plane as a mesh is the plane ---------------------------------------------

SIZE = (80, 60)
NUMBERS = ("rmse", "rel_rmse", "max_abs_error", "reference_peak", "ssim", "flip", "facet_agreement",
           "shadow_agreement", "groove_agreement", "height_agreement", "masked_fraction", "memory_kb",
           "max_cell_elements", "agreement_pixels")


def _records(scene, prepare, out_dir, view, light):
    from groovebench.compare import Settings, compare_view
    from reference.render import render_center

    settings = Settings(mode="center", size=SIZE, timing_frames=1, timing_warmup=0, timing_rounds=1,
                        timing_budget_ms=0.0)
    small = scene.with_resolution(*SIZE)
    cam = small.view(view.name)
    reference = render_center(small, cam, light)
    realtime = prepare(small).render(cam, light)
    record = compare_view(small, prepare(small), cam, light, settings, out_dir, reference=reference)
    return realtime, reference, record


@pytest.mark.parametrize("view", ["oblique", "grazing"])
def test_plane_as_a_mesh_gives_the_planes_numbers(tmp_path, prepare, view):
    plane_scene = catalogue_scene("star4")
    mesh = mesh_scene(plane_scene, plane_mesh_file(tmp_path, plane_scene.surface))
    cam, light = plane_scene.view(view), plane_scene.lights[0]
    rt_p, ref_p, rec_p = _records(plane_scene, prepare, tmp_path / "plane", cam, light)
    rt_m, ref_m, rec_m = _records(mesh, prepare, tmp_path / "mesh", cam, light)
    for a, b in ((rt_p, rt_m), (ref_p, ref_m)):
        assert (a.hit == b.hit).all()
        np.testing.assert_allclose(b.radiance, a.radiance, atol=1e-4 * a.radiance.max())
        np.testing.assert_allclose(b.position[b.hit], a.position[a.hit], atol=1e-4)
        assert (a.groove == b.groove).all() and (a.lit == b.lit).all()
    assert (rt_p.radiance > 0).mean() > 0.5, "nothing was lit: the comparison would prove nothing"
    # PSNR is compared as the mean squared error it stands for (relative to the peak): near
    # 120 dB, where both sit, float32 rounding alone moves the logarithm by whole dB.
    for rec in (rec_p, rec_m):
        rec["psnr_mse"] = 10 ** (-rec["psnr"] / 10)
    # Radiance figures (rmse, max_abs_error, the peak) within 1e-4 of the peak, as the images
    # above: the largest pixel error is one pixel's float32 rounding (4.1e-4 against 2.8e-4 of a
    # peak of 16 once the shader's blocks hold pattern coordinates).
    radiance = {"rmse", "max_abs_error", "reference_peak"}
    off = {key: (rec_p[key], rec_m[key]) for key in NUMBERS + ("psnr_mse",)
           if rec_m[key] != pytest.approx(rec_p[key], abs=1e-4 * (rec_p["reference_peak"] if key in radiance else 1))}
    assert not off, off


def test_shader_and_reference_agree_on_a_bent_mesh_away_from_the_fold(tmp_path, prepare):
    """Away from the fold both panels are planes: there the shader matches the reference as on
    the built-in plane (facet and height agreement), and the view sees both panels' grooves."""
    from groovebench.judge import geometric_agreement
    from reference.render import render_center
    from scenes.camera import base_points, interior_mask

    from scenes.model import Camera

    plane_scene = catalogue_scene("star4")
    scene = mesh_scene(plane_scene, bent_mesh(tmp_path, columns=12))
    # from above the fold, seeing 0.15 m of each panel beyond the triangles that touch it
    cam = Camera("over_fold", (0.0, -0.2, 0.3), (0.0, 0.0, 0.0), (0.0, 0.0, 1.0), 45.0, (160, 120))
    light = scene.lights[0]
    realtime = prepare(scene).render(cam, light)
    reference = render_center(scene, cam, light)
    uv, _ = base_points(scene.surface, cam)
    away = np.abs(uv[..., 0] - 0.5) > 1 / 12 + 0.02  # outside the triangles touching the fold
    mask = interior_mask(scene.surface, cam, 0.02) & away
    assert (mask & (uv[..., 0] < 0.5)).sum() > 300 and (mask & (uv[..., 0] > 0.5)).sum() > 300
    agreement = geometric_agreement(scene, realtime, reference, mask, cam.position)
    flat = geometric_agreement(plane_scene, prepare(plane_scene).render(cam, light),
                               render_center(plane_scene, cam, light), interior_mask(plane_scene.surface, cam, 0.02),
                               cam.position)
    for kind in ("facet", "height", "groove", "shadow"):
        assert agreement[kind].fraction >= min(0.98, flat[kind].fraction - 0.01), (kind, agreement[kind].fraction)
