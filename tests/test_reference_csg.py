"""The reference CSG mesh against the exact height oracle H of DESIGN.md, on every catalogue scene."""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np
import pytest

from reference.csg import build_solid, grooved_mesh, to_trimesh, export_ply
from scenes.geometry import height_field
from scenes.loader import load_scene

CATALOGUE = sorted((Path(__file__).resolve().parents[1] / "scenes" / "catalogue").glob("*.toml"))
SCENE_NAMES = [p.stem for p in CATALOGUE]


@functools.lru_cache(maxsize=None)
def scene_and_mesh(name: str):
    scene = load_scene(Path(CATALOGUE[SCENE_NAMES.index(name)]))
    return scene, grooved_mesh(scene)


def vertical_heights(mesh, uv: np.ndarray) -> np.ndarray:
    """Topmost mesh height above each ``uv`` (groove space), exact in double precision."""
    tri = mesh.groove_vertices[mesh.faces]
    a, b, c = tri[:, 0, :2], tri[:, 1, :2], tri[:, 2, :2]
    area = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
    keep = np.abs(area) > 1e-18  # vertical faces have no projected area
    a, b, c, area, hz = a[keep], b[keep], c[keep], area[keep], tri[keep, :, 2]
    p = uv[:, None, :]

    def cross(o, q):
        return (q[..., 0] - o[..., 0]) * (p[..., 1] - o[..., 1]) - (q[..., 1] - o[..., 1]) * (p[..., 0] - o[..., 0])

    w0, w1, w2 = cross(b, c) / area, cross(c, a) / area, cross(a, b) / area
    inside = (w0 >= -1e-12) & (w1 >= -1e-12) & (w2 >= -1e-12)
    h = w0 * hz[:, 0] + w1 * hz[:, 1] + w2 * hz[:, 2]
    return np.where(inside, h, -np.inf).max(axis=1)


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_watertight_and_consistently_wound(name):
    _, mesh = scene_and_mesh(name)
    tm = to_trimesh(mesh, "groove")
    assert tm.is_watertight and tm.is_winding_consistent
    assert tm.volume > 0, "faces must wind counter-clockwise seen from outside"


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_vertical_heights_match_H(name):
    scene, mesh = scene_and_mesh(name)
    uv = np.random.default_rng(1).uniform(0.01, 0.99, size=(2000, 2))
    err = np.abs(vertical_heights(mesh, uv) - height_field(scene, uv))
    assert err.max() <= 1e-5, f"max height error {err.max():.3g}"


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_no_vertex_above_H(name):
    scene, mesh = scene_and_mesh(name)
    v = mesh.groove_vertices
    top = v[v[:, 2] > -scene.surface.thickness / 2]
    # Vertices sit on H's discontinuities (wall edges): compare with H's supremum nearby.
    angles = np.linspace(0, 2 * math.pi, 16, endpoint=False)
    rings = [top[:, :2]] + [top[:, :2] + 1e-7 * np.array([math.cos(a), math.sin(a)]) for a in angles]
    h_sup = np.max([height_field(scene, np.clip(r, 0, 1)) for r in rings], axis=0)
    excess = top[:, 2] - h_sup
    assert excess.max() <= 1e-9, f"a vertex lies {excess.max():.3g} above H"


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_no_zero_volume_components(name):
    scene, mesh = scene_and_mesh(name)
    volumes = [p.volume() for p in build_solid(scene).decompose()]
    assert min(volumes) > 1e-9
    parts = to_trimesh(mesh, "groove").split(only_watertight=False)
    assert len(parts) == len(volumes) and min(abs(p.volume) for p in parts) > 1e-9


def first_crossing(scene, origin: np.ndarray, direction: np.ndarray, t_max: float, step: float) -> np.ndarray:
    """Per ray, the first t where the ray's height meets H: marched, then bisected."""
    t = np.arange(0.0, t_max + step, step)
    pts = origin[:, None, :] + t[None, :, None] * direction[:, None, :]
    below = pts[..., 2] <= height_field(scene, pts[..., :2].reshape(-1, 2)).reshape(pts.shape[:2])
    first = np.argmax(below, axis=1)
    assert below[np.arange(len(first)), first].all(), "a ray never reached the surface"
    lo, hi = t[first - 1], t[first]
    for _ in range(50):
        mid = (lo + hi) / 2
        p = origin + mid[:, None] * direction
        under = p[:, 2] <= height_field(scene, p[:, :2])
        hi, lo = np.where(under, mid, hi), np.where(under, lo, mid)
    return hi


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_grazing_rays_agree_with_H(name):
    from reference.mitsuba_scene import mitsuba_scene
    from reference.render import trace

    scene, _ = scene_and_mesh(name)
    rng = np.random.default_rng(2)
    n, theta = 400, math.radians(80.0)
    phi = rng.uniform(0, 2 * math.pi, n)
    direction = np.stack([math.sin(theta) * np.cos(phi), math.sin(theta) * np.sin(phi), -math.cos(theta) * np.ones(n)], 1)
    h_top = scene.h_max + 1e-3
    origin = np.concatenate([rng.uniform(0.15, 0.85, (n, 2)), np.full((n, 1), h_top)], axis=1)
    t_max = (h_top - scene.h_min + 1e-3) / math.cos(theta)
    t_true = first_crossing(scene, origin, direction, t_max, step=2e-5)
    expected = origin + t_true[:, None] * direction

    surface = scene.surface
    world_o = surface.to_world(origin)
    world_d = surface.to_world(origin + direction) - world_o
    out = trace(mitsuba_scene(scene), world_o, world_d / np.linalg.norm(world_d, axis=1, keepdims=True), scene.lights[0])
    assert out["hit"].all()
    err = np.linalg.norm(surface.to_groove(out["position"]) - expected, axis=1)
    assert err.max() <= 1e-5, f"grazing ray hit {err.max():.3g} away from where it meets H"


def _length_inside_unit_square(p0: np.ndarray, p1: np.ndarray) -> float:
    lo, hi = 0.0, 1.0
    delta = p1 - p0
    for axis in range(2):
        if delta[axis] == 0:
            if not 0 <= p0[axis] <= 1:
                return 0.0
            continue
        ta, tb = sorted(((0 - p0[axis]) / delta[axis], (1 - p0[axis]) / delta[axis]))
        lo, hi = max(lo, ta), min(hi, tb)
    return max(0.0, hi - lo) * float(np.linalg.norm(delta))


def test_v_groove_removed_volume_is_closed_form():
    scene, mesh = scene_and_mesh("v_groove")
    (groove,) = scene.grooves
    profile = scene.profiles[groove.profile]
    width, depth = profile.d_max - profile.d_min, -profile.h_min
    length = _length_inside_unit_square(*map(np.array, groove.path.points))
    expected = width * depth / 2 * length
    removed = scene.surface.thickness - build_solid(scene).volume()
    assert removed == pytest.approx(expected, rel=1e-9)
    assert scene.surface.thickness - to_trimesh(mesh, "groove").volume == pytest.approx(expected, rel=1e-9)


def test_v_groove_faces_carry_their_materials():
    scene, mesh = scene_and_mesh("v_groove")
    centroid = mesh.groove_vertices[mesh.faces].mean(axis=1)
    names = np.array(mesh.material_names)[mesh.material]
    facing_up = mesh.face_normals("groove")[:, 2] > 1e-6  # the slab's walls and bottom are base too
    in_v = facing_up & (centroid[:, 2] < -1e-9)
    assert in_v.sum() >= 2 and (names[in_v] == scene.grooves[0].material).all()
    assert (names[~in_v] == scene.surface.material).all()


def test_world_vertices_and_ply(tmp_path):
    import trimesh

    scene, mesh = scene_and_mesh("lipped_scratch")
    np.testing.assert_allclose(mesh.vertices, scene.surface.to_world(mesh.groove_vertices), atol=1e-15)
    path = tmp_path / "mesh.ply"
    export_ply(mesh, path)
    loaded = trimesh.load(path, process=False)
    np.testing.assert_allclose(loaded.vertices, mesh.vertices)
    np.testing.assert_array_equal(loaded.faces, mesh.faces)


def test_mitered_closed_and_crossing_paths():
    """Not in the catalogue yet: a 48-segment lipped ring, an L with a miter, a crossing V."""
    import tomllib

    from scenes.loader import scene_from_dict

    with open(CATALOGUE[SCENE_NAMES.index("parallel")], "rb") as f:
        data = tomllib.load(f)
    ring = [[0.3 + 0.2 * math.cos(a), 0.5 + 0.2 * math.sin(a)] for a in np.linspace(0, 2 * math.pi, 48, endpoint=False)]
    data["grooves"] = [
        {"name": "ring", "profile": "lipped", "material": "dark", "closed": True, "path": ring},
        {"name": "L", "profile": "square", "material": "groove", "path": [[0.1, 0.1], [0.8, 0.15], [0.75, 0.9]]},
        {"name": "cross", "profile": "v", "material": "groove", "path": [[0.05, 0.6], [0.95, 0.45]]},
    ]
    scene = scene_from_dict(data)
    mesh = grooved_mesh(scene)
    tm = to_trimesh(mesh, "groove")
    assert tm.is_watertight and tm.is_winding_consistent and len(tm.split(only_watertight=False)) == 1
    uv = np.random.default_rng(4).uniform(0.01, 0.99, size=(5000, 2))
    err = np.abs(vertical_heights(mesh, uv) - height_field(scene, uv))
    assert err.max() <= 1e-5, f"max height error {err.max():.3g}"
