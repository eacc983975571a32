"""The rasterised true mesh (realtime/raster_mesh.py) against what it must get exactly right: the
plain frame on a groove-free plane, the true mesh's points and facets on a V groove, the
reference's per-face materials and groove labels (ties included), and a shadow map whose errors
lie where a shadow map's errors can lie: within a few texels of a shadow or terminator edge."""

import math

import numpy as np
import pytest

import metrics
from groovebench.refcache import cached_reference
from realtime.raster_mesh import RasterMeshError, light_view_projection
from realtime.techniques import create
from scenes.camera import interior_mask
from scenes.geometry import height_field
from scenes.model import PointLight
from tests.conftest import catalogue_scene

FLOAT32_EPS = float(np.finfo(np.float32).eps)


def reference(scene, cam, lamp):
    from reference.render import render_center

    return cached_reference(scene, cam, lamp, "center", 1, 0, lambda: render_center(scene, cam, lamp))


@pytest.mark.parametrize("view", ["oblique", "grazing"])
@pytest.mark.parametrize("light", ["key", "low_sun"])
def test_on_the_groove_free_plane_the_mesh_is_the_parity_image(gl, prepare_technique, view, light):
    """With no grooves the true mesh is the base plane (and the slab's unseen sides): the frame is
    the plain technique's within the parity tolerances, facet and lit state equal everywhere."""
    scene = catalogue_scene("flat").with_resolution(80, 60)
    cam, lamp = scene.view(view), scene.light(light)
    mesh = prepare_technique("mesh", scene).render(cam, lamp)
    plain = prepare_technique("plain", scene).render(cam, lamp)
    mask = interior_mask(scene.surface, cam, 0.01)
    assert mask.mean() > 0.5 and np.array_equal(mesh.hit[mask], plain.hit[mask])
    assert metrics.rel_rmse(mesh.radiance, plain.radiance, mask) <= scene.tolerance("parity_rel_rmse").value
    peak = float(plain.radiance[mask].max())
    assert metrics.max_abs_error(mesh.radiance, plain.radiance, mask) <= scene.tolerance("parity_max_abs_of_peak").value * peak
    assert metrics.normal_agreement(mesh.normal, plain.normal, mesh.hit, plain.hit, mask).fraction == 1.0
    assert metrics.shadow_agreement(mesh.lit, plain.lit, mesh.hit, plain.hit, mask).fraction == 1.0


V_HALF_WIDTH, V_DEPTH = 0.004, 0.003  # catalogue v_groove: along u at v = 0.5


@pytest.mark.parametrize("view", ["oblique", "grazing"])
def test_on_a_v_groove_its_points_lie_on_the_true_mesh_and_its_normals_are_the_facets(gl, prepare_technique, view):
    """Every point seen lies on the true surface (H, the oracle the mesh matches to 1e-14) to
    float32 precision: 4 float32 ulps of the coordinates the ray is computed from (|eye| + |p|).
    Every normal is its facet's (the V's two faces, the base), the groove label its face's, away
    from the facet edges by more than that precision."""
    scene = catalogue_scene("v_groove").with_resolution(160, 120)
    cam = scene.view(view)
    frame = prepare_technique("mesh", scene).render(cam, scene.lights[0])
    world = frame.position[frame.hit].astype(np.float64)
    uvh = scene.surface.to_groove(world)
    bound = 4 * FLOAT32_EPS * (np.linalg.norm(cam.position) + np.linalg.norm(world, axis=1))
    off = np.abs(uvh[:, 2] - height_field(scene, uvh[:, :2]))
    assert (off <= bound).all(), f"up to {off.max():.3g} off the true surface (bound {bound.max():.3g})"

    slope = V_DEPTH / V_HALF_WIDTH
    faces = {"left": (0.0, slope, 1.0), "right": (0.0, -slope, 1.0), "base": (0.0, 0.0, 1.0)}
    inverse_t = np.linalg.inv(scene.surface.jacobian()).T  # a groove-space normal to world
    d = uvh[:, 1] - 0.5
    clear = np.min(np.abs(d[:, None] - np.array([-V_HALF_WIDTH, 0.0, V_HALF_WIDTH])), axis=1) > 1e-6
    where = {"left": clear & (d > -V_HALF_WIDTH) & (d < 0), "right": clear & (d > 0) & (d < V_HALF_WIDTH),
             "base": clear & (np.abs(d) > V_HALF_WIDTH)}
    normals, grooves = frame.normal[frame.hit], frame.groove[frame.hit]
    # the grazing view, from -v, sees the left face (facing +v) from behind: hidden
    assert sum(mask.sum() > 50 for mask in where.values()) >= 2
    for name, mask in where.items():
        if not mask.any():
            continue
        expected = inverse_t @ np.array(faces[name])
        expected /= np.linalg.norm(expected)
        angle = metrics.normal_angle_deg(normals[mask], np.broadcast_to(expected, normals[mask].shape))
        assert angle.max() < 1e-3, f"{name}: up to {angle.max():.3g} degrees off its facet"
        assert (grooves[mask] == (-1 if name == "base" else 0)).all(), name


def test_materials_and_groove_labels_are_the_references_per_face_ties_included(gl, prepare_technique):
    """tie_crossing: two grooves of equal depth and different materials cross, their coplanar floors
    and lips tie and the lower index wins (scenes/csg.py). Wherever the mesh and the reference see
    the same point, they see the same groove and shade it the same: same facet, same material."""
    scene = catalogue_scene("tie_crossing").with_resolution(160, 120)
    cam, lamp = scene.view("oblique"), scene.light("key")
    frame = prepare_technique("mesh", scene).render(cam, lamp)
    ref = reference(scene, cam, lamp)
    same = frame.hit & ref.hit & (np.linalg.norm(frame.position - ref.position, axis=-1) < 1e-6)
    same &= (frame.lit == ref.lit) & (metrics.normal_angle_deg(frame.normal, ref.normal) < 1e-3)
    assert same.mean() > 0.9
    seen = np.unique(ref.groove[same])
    assert {-1, 0, 1} <= set(seen.tolist())
    assert np.array_equal(frame.groove[same], ref.groove[same])
    rel = np.abs(frame.radiance[same] - ref.radiance[same]) / np.maximum(ref.radiance[same], 1e-6)
    assert np.quantile(rel, 0.999) < 1e-3 and rel.max() < 1e-2, f"radiance off by up to {rel.max():.3g}"


def _light_texels(prepared, light, points: np.ndarray) -> np.ndarray:
    """Shadow-map texel coordinates (N, 2) of world points (N, 3) for ``light``."""
    clip = np.concatenate([points, np.ones((len(points), 1))], 1) @ prepared.light_view_projection(light).T
    return (clip[:, :2] / clip[:, 3:] * 0.5 + 0.5) * prepared.technique.shadow_map


def _distance_to_lines(points: np.ndarray, lines: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """Distance of 2D points (N, 2) to the nearest of the infinite lines through ``(a, b)``."""
    out = np.full(len(points), np.inf)
    for a, b in lines:
        t = (b - a) / np.linalg.norm(b - a)
        out = np.minimum(out, np.abs((points - a) @ np.array([-t[1], t[0]])))
    return out


#: Texels: a differing pixel's point lies within this distance of a shadow or terminator edge in
#: the map. Nearest lookup answers for a point with its texel's centre, up to a half-diagonal
#: (0.71) away; the slope-scaled bias may move the edge a little more across a receiver (measured:
#: the farthest differing pixel 0.58 texels from an edge at 256 texels, 0.44 at 1024; with the bias
#: off, self-shadowing acne puts thousands of wrong pixels up to 88 texels from any edge).
EDGE_TEXELS = 1.0


@pytest.mark.parametrize("side", [256, 1024])
def test_shadow_map_errors_lie_within_a_few_texels_of_a_shadow_edge(gl, prepare_technique, side):
    """v_groove under the low sun: the groove's near rim shadows its far face. The mesh's lit
    state agrees with the reference's (exact light rays) on most pixels, differs on some, and
    every pixel that differs lies, in the shadow map, within EDGE_TEXELS of the projection of one
    of the groove's edges (the rims, which cast the shadow, and the crease, where the light
    turns away): the map's error is a texel's, nowhere else. Measured on llvmpipe at 160 x 120:
    70 of 19,200 pixels differ at 256 texels a side, 29 at 1024."""
    scene = catalogue_scene("v_groove").with_resolution(160, 120)
    cam, lamp = scene.view("oblique"), scene.light("low_sun")
    prepared = prepare_technique("mesh", scene, shadow_map=side)
    frame = prepared.render(cam, lamp)
    ref = reference(scene, cam, lamp)
    mask = interior_mask(scene.surface, cam, 0.01)
    # the same point seen: what differs there is the light's answer alone
    same = mask & frame.hit & ref.hit & (np.linalg.norm(frame.position - ref.position, axis=-1) < 1e-6)
    assert same.sum() > 0.9 * mask.sum()
    assert (~ref.lit[same]).sum() > 100, "no shadow in view: the case tests nothing"
    differ = same & (frame.lit != ref.lit)
    agreement = 1 - differ.sum() / same.sum()
    print(f"shadow map {side}: {differ.sum()} of {same.sum()} pixels differ ({agreement:.4f} agree)")
    assert 0 < differ.sum() and agreement > 0.97
    edges = []
    for v, h in ((0.5 - V_HALF_WIDTH, 0.0), (0.5, -V_DEPTH), (0.5 + V_HALF_WIDTH, 0.0)):
        ends = scene.surface.to_world(np.array([[0.0, v, h], [1.0, v, h]]))
        a, b = _light_texels(prepared, lamp, ends)
        edges.append((a, b))
    distance = _distance_to_lines(_light_texels(prepared, lamp, frame.position[differ].astype(np.float64)), edges)
    assert distance.max() <= EDGE_TEXELS, f"a differing pixel {distance.max():.2f} texels from any edge"


def test_more_shadow_texels_fewer_wrong_pixels(gl, prepare_technique):
    scene = catalogue_scene("v_groove").with_resolution(160, 120)
    cam, lamp = scene.view("oblique"), scene.light("low_sun")
    ref = reference(scene, cam, lamp)
    wrong = []
    for side in (128, 512, 2048):
        frame = prepare_technique("mesh", scene, shadow_map=side).render(cam, lamp)
        wrong.append(int((frame.hit & ref.hit & (frame.lit != ref.lit)).sum()))
    assert wrong[0] > wrong[1] > wrong[2], wrong


def test_the_shadow_maps_box_holds_the_mesh_and_a_point_light_inside_it_is_refused():
    lo, hi = np.array([-0.5, -0.5, -0.05]), np.array([0.5, 0.5, 0.002])
    corners = np.array([[x, y, z, 1.0] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    scene = catalogue_scene("flat")
    for light in scene.lights:
        clip = corners @ light_view_projection(light, lo, hi).T
        ndc = clip[:, :3] / clip[:, 3:]
        assert (clip[:, 3] > 0).all() and (np.abs(ndc) <= 1 + 1e-9).all(), light.name
        assert np.abs(ndc[:, :2]).max() > 1 - 1e-9  # fitted: some corner on the box's edge
    inside = PointLight("lamp", (0.0, 0.0, -0.01), (1.0, 1.0, 1.0))
    with pytest.raises(RasterMeshError, match="mesh: light 'lamp': .*cube maps are not implemented"):
        light_view_projection(inside, lo, hi)


def test_bad_parameters_are_refused(gl_context):
    for params, field in (({"shadow_map": 0}, "shadow_map"), ({"shadow_map": 1 << 20}, "shadow_map"),
                          ({"slope_bias": -1.0}, "slope_bias")):
        with pytest.raises(RasterMeshError, match=f"mesh: {field}"):
            create("mesh", gl_context, **params)


def test_memory_is_buffers_face_texels_and_shadow_texels(gl, prepare_technique):
    scene = catalogue_scene("v_groove").with_resolution(80, 60)
    prepared = prepare_technique("mesh", scene, shadow_map=64)
    facts = prepared.technique_facts
    n_vert, n_tri = len(prepared.mesh.vertices), len(prepared.mesh.faces)
    assert (facts.extras["vertices"], facts.extras["triangles"]) == (n_vert, n_tri)
    assert facts.memory_bytes == n_vert * 12 + n_tri * 12 + math.ceil(n_tri / min(n_tri, 4096)) * min(n_tri, 4096) * 16 \
        + 64 * 64 * 4
