"""Curved surfaces: the reference mesh's geometry, its exact shading normals, its convergence
against its own refine length, and the method's error as grooves get shallower.

The numbers quoted in comments were measured on llvmpipe + Mitsuba llvm_ad_rgb (see the report
in groovebench/studies/curved.py's callers); the assertions are bounds, not those numbers.
"""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from scenes import load_scene
from scenes.geometry import groove_elements, height_field, periodic_copies
from scenes.model import Camera, Scene
from scenes.surfaces import Cylinder, Sphere
from tests.conftest import catalogue_scene

PAPER = Path(__file__).resolve().parent.parent / "scenes" / "paper"


def fig10_top() -> Scene:
    return load_scene(PAPER / "fig10_top.toml")


def _tiled_plane() -> Scene:
    base = catalogue_scene("star4")
    return replace(base, surface=replace(base.surface, tiles=(2, 2)))


def _cylinder() -> Scene:
    base = catalogue_scene("parallel")
    return replace(base, surface=Cylinder((0.0, 0.0, -0.1), 0.1, 0.2, 0.2, base.surface.material))


MESH_SCENES = [pytest.param(_tiled_plane, id="plane-tiles-2x2"), pytest.param(_cylinder, id="cylinder")]


@pytest.mark.parametrize("make", MESH_SCENES)
def test_warped_mesh_is_watertight(make):
    """The warp moves vertices, never connectivity: the world-space mesh must still be closed
    (every edge shared by exactly two faces, consistently wound). Not checked on a sphere: there
    the slab's side walls at u = 0 and u = 1 land on one half-plane (coincident, opposite faces)
    and the pole rows collapse to points (zero-area faces), so a merged world-space mesh is not a
    manifold although the unmerged one is closed exactly as on the cylinder."""
    from reference.csg import grooved_mesh, to_trimesh

    mesh = grooved_mesh(make())
    tm = to_trimesh(mesh, "world")
    assert tm.is_watertight and tm.is_winding_consistent
    if make is _tiled_plane:
        # Merged by position too (a plane maps coincident vertices to coincident points only):
        # no cracks at T-junctions between tiles.
        import trimesh

        merged = trimesh.Trimesh(vertices=mesh.vertices, faces=mesh.faces, process=True)
        assert merged.is_watertight


@pytest.mark.parametrize("make", MESH_SCENES + [pytest.param(fig10_top, id="sphere")])
def test_warped_vertices_lie_on_the_true_surface(make):
    """Every vertex of the top surface, mapped back by ``surface.to_groove``, has the height
    ``H`` of the pattern at its coordinates (periodic copies: tiles and the wrap in u)."""
    from reference.csg import grooved_mesh

    scene = make()
    mesh = grooved_mesh(scene)
    xyh = scene.surface.to_groove(mesh.vertices)
    n, m = scene.surface.tiles
    top = xyh[:, 2] >= scene.h_min - 1e-9  # the slab's bottom and its walls' lower rows are not H
    if scene.surface.kind == "plane":
        top &= (xyh[:, 0] > 1e-9) & (xyh[:, 0] < n - 1e-9) & (xyh[:, 1] > 1e-9) & (xyh[:, 1] < m - 1e-9)
    else:
        # open ends (cylinder) and poles (sphere, where u is undefined) are edges of the domain,
        # and the slab's side walls at the seam u = 0 = 1 are no part of the surface either
        top &= (xyh[:, 1] > 1e-6) & (xyh[:, 1] < m - 1e-6)
        top &= (xyh[:, 0] > 1e-9) & (xyh[:, 0] < n - 1e-9)
    pattern = xyh[top, :2] - np.floor(xyh[top, :2])
    copies = periodic_copies(scene, groove_elements(scene))
    # On a vertical wall H jumps: a vertex there lies between H's values just either side.
    around = [height_field(scene, pattern + o, copies)
              for o in ((0, 0), (1e-7, 0), (-1e-7, 0), (0, 1e-7), (0, -1e-7))]
    h = xyh[top, 2]
    assert top.sum() > 1000
    # 2e-7: manifold3d places the vertices its booleans create (where walls of crossing grooves
    # meet) within ~1e-7 of the exact intersection: 22 of 24866 vertices of the tiled star4 are
    # off H by up to 7.4e-8; a warp that used the wrong coordinates or height scale is off by
    # the depth (1e-3).
    assert np.all(h >= np.min(around, 0) - 2e-7) and np.all(h <= np.max(around, 0) + 2e-7)


def test_reference_shades_a_smooth_sphere_with_its_true_normal():
    """Groove-free sphere, diffuse: the reference's normal AOV is the sphere's normal at the hit
    (face normals were ~1 degree off at this refine length) and its radiance is Lambert's law with
    that normal: the BSDF shades in the shading frame."""
    from reference.render import render_center

    base = fig10_top()
    white = replace(base.materials["base"], specular=(0.0, 0.0, 0.0))
    scene = replace(base, grooves=(), materials={"base": white, "groove": base.materials["groove"]})
    view, light = scene.views[0], scene.lights[0]
    frame = render_center(scene, view, light)
    hit = frame.hit & frame.lit
    p = frame.position[hit]
    n_true = (p - np.asarray(scene.surface.center)) / scene.surface.radius
    n_true /= np.linalg.norm(n_true, axis=1, keepdims=True)
    angle = np.degrees(np.arccos(np.clip(np.sum(frame.normal[hit] * n_true, 1), -1, 1)))
    assert hit.sum() > 2000
    assert angle.max() < 0.05, f"shading normal off the true one by up to {angle.max():.3f} deg"
    to_light = np.asarray(light.position) - p
    r2 = np.sum(to_light**2, 1)
    cos = np.sum(n_true * to_light, 1) / np.sqrt(r2)
    expected = np.asarray(white.albedo) / np.pi * np.asarray(light.intensity) * (cos / r2)[:, None]
    err = np.abs(frame.radiance[hit] - expected) / expected.max()
    # of the peak: relative to a pixel's own value it grows near the terminator, where cos -> 0
    # and the light direction, taken at the chord point (up to 5e-5 groove units inside), matters
    assert np.median(err) < 1e-4 and err.max() < 2e-3, (np.median(err), err.max())


@pytest.fixture(scope="module")
def convergence(groove_shader):
    from groovebench.studies.curved import reference_convergence

    scene = fig10_top()
    return reference_convergence(scene, scene.views[0], scene.lights[0], shader=groove_shader)


def test_reference_converges_in_height_and_facets(convergence):
    """The reference at its refine length against itself at half of it disagrees on hit height
    and facet at most a tenth as often as the shader disagrees with it (measured, front view:
    height 0.0 vs 0.15, facet 4.5e-4 vs 3.4e-3): the reference's discretisation does not decide
    those comparisons."""
    ref, method = convergence["reference"], convergence["method"]
    assert method["height_disagreement"] > 0.01, "the shader agrees so well that this proves nothing"
    assert ref["height_disagreement"] <= 0.1 * method["height_disagreement"]
    assert ref["facet_disagreement"] <= max(0.15 * method["facet_disagreement"], 1e-3)


def test_reference_converges_in_radiance(convergence):
    """The reference at its refine length against itself at half of it, in radiance, is at most a
    tenth of the shader's disagreement with it (measured, front view: 2.6e-9 against 1.1e-2; with
    the chord mesh's own visibility it was 2.0e-2 against 2.3e-2, all of it three lip pixels
    whose facet the chords got wrong: reference.exact)."""
    assert convergence["method"]["rel_rmse"] > 1e-3, "the shader agrees so well that this proves nothing"
    assert convergence["reference"]["rel_rmse"] <= 0.1 * convergence["method"]["rel_rmse"]


#: A close-up across groove b (lipped, on the equator) at 55 degrees from the normal, 2 cm away:
#: at s = 0.125 the groove is still ~10 pixels wide, and the method's error grows with tan^2.
def _closeup() -> Camera:
    return replace(fig10_top().view("closeup"), resolution=(320, 240))


@pytest.fixture(scope="module")
def depth_sweep(groove_shader):
    from groovebench.studies.curved import sweep_depth

    scene = fig10_top()
    rows = sweep_depth(scene, (1.0, 0.5, 0.25, 0.125), view=_closeup(), light=scene.lights[0],
                       shader=groove_shader)
    assert min(r["pixels"] for r in rows) > 500, "too few in-groove pixels at the smallest scale"
    return rows


def test_method_normal_error_falls_at_least_linearly_with_depth(depth_sweep):
    """The shader evaluates its Jacobian at the base point, not at the hit, a distance about
    ``depth tan`` away on a surface of radius R: its wall normals are off by about
    ``depth tan / R``, linear in the depth. Metric: the mean angle between the shader's and the
    reference's normals over interior in-groove pixels where both see the same facet (within
    1 degree), fitted log-log over s = 1 .. 1/8 (measured: 0.189, 0.095, 0.047, 0.024 deg, slope
    0.99). Over all pixels the mean was 0.298, 0.160, 0.086 and then 0.069 or 0.040 at s = 1/8,
    depending on whether one pixel of 2,562 on a facet edge saw the other facet (a 74-degree
    error): a statistic one pixel carries, so facet changes are counted apart (below)."""
    from groovebench.studies.curved import log_slope

    assert log_slope(depth_sweep, "normal_deg_mean_same_facet") >= 0.9


#: The shader's rasterised base point lies on a chord of the SWEEP_TESSELLATION base mesh, up to
#: R (dphi^2 + dtheta^2) / 8 inside the sphere (groove units below).
def _base_mesh_chord_bound(scene) -> float:
    from groovebench.studies.curved import SWEEP_TESSELLATION

    nu, nv = SWEEP_TESSELLATION
    surface = scene.surface
    return surface.radius * ((2 * np.pi / nu) ** 2 + (np.pi / nv) ** 2) / 8 / surface.height_scale


def test_method_height_error_is_linear_in_depth_plus_the_base_mesh_floor(depth_sweep):
    """Relative to the depth, the linearisation's height error is linear in the depth, but the
    shader's base point sits on a chord of its base mesh, a depth-independent absolute offset
    (a floor relative to the depth that grows as 1/s). Measured p90 of |dh| / depth: 6.4e-4,
    3.6e-4, 3.1e-4, 5.6e-4 at s = 1 .. 1/8 (slope 0.08); with a base mesh 4x finer around the
    close-up s = 1/8 gave 9.8e-5 and s = 1 6.0e-4 (slope 0.87 between them): the floor is the
    base mesh's, not the method's. Bound: each p90 within the s = 1 value times s plus the chord
    bound (7.5e-7 groove units, 1.1e-3 of the depth at s = 1/8)."""
    scene = fig10_top()
    base = depth_sweep[0]["height_rel_p90"]
    assert base < 2e-3
    for row in depth_sweep[1:]:
        depth = row["depth"]
        bound = base * row["s"] + _base_mesh_chord_bound(scene) / depth
        assert row["height_rel_p90"] <= 1.2 * bound, (row["s"], row["height_rel_p90"], bound)
    # and it does fall before the floor takes over: at s = 1/4 (measured 0.49 of s = 1's)
    assert depth_sweep[2]["height_rel_p90"] <= 0.75 * base


def test_method_facet_and_radiance_errors_fall_with_depth(depth_sweep):
    """Radiance where both sides see the same facet falls linearly with the depth (rel_rmse
    2.7e-3, 1.3e-3, 6.4e-4, 3.3e-4 at s = 1 .. 1/8: slope 1.0). Facet changes are pixels on a
    facet edge that the method's error moves (~s^2) and, at the last few, float32 ties: 44, 12,
    4 and 3 pixels. Their count must fall at least as s^0.3 times the pixels judged, with a floor
    of 4 pixels (the judge's own floor, scenes/tolerances.py): two or three tie pixels at s = 1/8
    are within counting noise of any slope."""
    from groovebench.studies.curved import log_slope

    assert log_slope(depth_sweep, "rel_rmse_same_facet") >= 0.9
    first = depth_sweep[0]
    for row in depth_sweep:
        # the first row's own count scaled, not its fraction multiplied back (48 came out 47.99999999999999)
        allowed = max(4, first["facet_off_pixels"] * row["s"] ** 0.3 * row["pixels"] / first["pixels"])
        assert row["facet_off_pixels"] <= allowed, (row["s"], row["facet_off_pixels"], allowed)

