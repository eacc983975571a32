"""The groove shader against analytic truth: the shading formula and the height oracle.

Straight grooves first (the point seen and the lit state against H); then the catalogue's ends,
corners, T-junctions, crossings and lips from above and oblique: the point seen on H, the normal
H's (faces and walls), the groove seen the tie rule's (``scenes.geometry.surface_groove``), and
each lit facet's radiance the analytic GGX's. ``groovebench mutate`` relies on these to catch a
dropped cap clip, a flipped tie rule, a wall normal's sign, an early-out too eager, a GGX term.
"""

from dataclasses import replace

import numpy as np
import pytest

from scenes.camera import base_points, pixel_rays
from scenes.geometry import height_field, surface_groove
from scenes.model import PointLight
from tests.analytic import shade
from tests.conftest import catalogue_scene

GROOVED = ["v_groove", "lipped_scratch", "square_groove", "parallel"]


def irradiance_and_direction(light, points):
    if isinstance(light, PointLight):
        to_light = np.asarray(light.position) - points
        r2 = np.sum(to_light**2, -1, keepdims=True)
        return np.asarray(light.intensity) / r2, to_light
    return np.broadcast_to(np.asarray(light.irradiance), points.shape), np.broadcast_to(-np.asarray(light.direction), points.shape)


@pytest.mark.parametrize("view", ["oblique", "grazing"])
@pytest.mark.parametrize("light", ["key", "low_sun"])
def test_flat_plane_matches_the_shading_formula(gl, prepare, view, light):
    scene = catalogue_scene("flat")
    cam = scene.view(view)
    lamp = scene.light(light)
    frame = prepare(scene).render(cam, lamp)
    uv, hit = base_points(scene.surface, cam)
    points = scene.surface.to_world(np.concatenate([uv, np.zeros(uv.shape[:-1] + (1,))], -1))
    irradiance, to_light = irradiance_and_direction(lamp, points)
    expected = shade(scene.materials[scene.surface.material], np.broadcast_to(scene.surface.normal, points.shape),
                     np.asarray(cam.position) - points, to_light, irradiance)
    assert frame.hit[hit].all()
    rel = np.abs(frame.radiance - expected)[hit].max() / expected[hit].max()
    assert rel < 1e-5, f"largest error {rel:.2e} of the peak"


@pytest.mark.parametrize("view", ["oblique", "grazing"])
@pytest.mark.parametrize("light", ["key", "low_sun"])
def test_plain_shader_equals_groove_shader_without_grooves(gl, prepare, view, light):
    """The plain shader, the overhead ratio's baseline, shades the same surface the same way."""
    scene = catalogue_scene("flat")
    cam = scene.view(view)
    lamp = scene.light(light)
    plain = prepare(scene).render(cam, lamp, program="plain")
    grooves = prepare(scene).render(cam, lamp)
    assert plain.hit.all() and grooves.hit.all()
    assert np.abs(plain.radiance - grooves.radiance).max() <= 1e-6 * grooves.radiance.max()
    np.testing.assert_allclose(plain.normal, grooves.normal, atol=1e-6)


@pytest.mark.parametrize("name", GROOVED)
def test_groove_shader_without_grooves_equals_the_flat_scene(gl, prepare, name):
    scene = catalogue_scene(name)
    flat = replace(scene, grooves=())
    frame = prepare(flat).render(scene.views[0], scene.lights[0])
    reference = prepare(catalogue_scene("flat")).render(scene.views[0], scene.lights[0])
    assert np.array_equal(frame.radiance, reference.radiance)


def _to_groove(scene, world):
    return scene.surface.to_groove(world.reshape(-1, 3))


def on_true_surface(scene, uvh, tol=1e-6):
    """The point lies on H, or on a vertical wall of H: between H's values just around it."""
    around = [height_field(scene, uvh[:, :2] + offset) for offset in
              ((0, 0), (tol, 0), (-tol, 0), (0, tol), (0, -tol))]
    return (uvh[:, 2] >= np.min(around, 0) - tol) & (uvh[:, 2] <= np.max(around, 0) + tol)


@pytest.mark.parametrize("view", ["oblique", "grazing"])
@pytest.mark.parametrize("name", GROOVED)
def test_visible_point_is_the_first_hit_on_the_true_surface(gl, prepare, name, view):
    """Every pixel's point lies on H (to 1e-6, walls included) and nothing of H stands between it and the eye."""
    scene = catalogue_scene(name)
    cam = scene.view(view)
    frame = prepare(scene).render(cam, scene.lights[0])
    hit = frame.hit.ravel()
    uvh = _to_groove(scene, frame.position)[hit]
    on_surface = on_true_surface(scene, uvh)
    eye = scene.surface.to_groove(np.asarray(cam.position))
    # Sample the eye segment where it is low enough to meet grooves (above h_max it cannot).
    s = np.linspace(0.0, 1.0, 97)[1:-1]
    t_top = np.clip((scene.h_max - uvh[:, 2]) / (eye[2] - uvh[:, 2]), 0.0, 1.0)
    samples = uvh[:, None, :] + (s[None, :, None] * t_top[:, None, None]) * (eye - uvh)[:, None, :]
    heights = height_field(scene, samples[..., :2].reshape(-1, 2)).reshape(samples.shape[:2])
    unoccluded = np.all(samples[..., 2] >= heights - 1e-6, axis=1)
    bad = ~(on_surface & unoccluded)
    assert bad.mean() <= 1e-3, f"{bad.sum()} of {bad.size} pixels not on the first surface hit"
    assert uvh[:, 2].min() < -1e-4, "no pixel sees into a groove: the view misses the grooves"


@pytest.mark.parametrize("light", ["key", "low_sun"])
@pytest.mark.parametrize("name", GROOVED)
def test_lit_state_matches_the_height_oracle(gl, prepare, name, light):
    scene = catalogue_scene(name)
    cam = scene.views[0]
    lamp = scene.light(light)
    frame = prepare(scene).render(cam, lamp)
    hit = frame.hit.ravel()
    world = frame.position.reshape(-1, 3)[hit]
    uvh = scene.surface.to_groove(world)
    _, to_light = irradiance_and_direction(lamp, world)
    light_g = to_light @ np.linalg.inv(scene.surface.jacobian()).T
    # march from the point up to h_max towards the light
    t_top = (scene.h_max - uvh[:, 2]) / light_g[:, 2]
    s = np.linspace(0.0, 1.0, 129)[1:]
    samples = uvh[:, None, :] + (s[None, :, None] * t_top[:, None, None]) * light_g[:, None, :]
    heights = height_field(scene, samples[..., :2].reshape(-1, 2)).reshape(samples.shape[:2])
    unblocked = np.all(samples[..., 2] >= heights - 1e-7, axis=1)
    facing = np.sum(frame.normal.reshape(-1, 3)[hit] * to_light, -1) > 0
    expected = unblocked & facing
    got = frame.lit.ravel()[hit]
    assert (got != expected).mean() <= 2e-3, f"{(got != expected).sum()} of {got.size} pixels disagree"
    assert (~unblocked & facing).sum() > 0 or light == "key", "the low light casts no shadow: the test sees nothing"


# --------------------------------------------------------------------------- ends, corners, crossings, lips
#
# The cases above are straight grooves only. These check the shader against the height oracle
# H(u, v) on the catalogue's ends, corners, T-junctions, crossings and lips, from above and
# oblique, through its AOVs (point seen, normal, groove) at small sizes.

FEATURES = ["fig7_isolated_end", "fig7_corner", "fig7_intersected_end", "fig7_intersection", "closed_square",
            "depths_crossing", "protrude_dig_crossing", "crossing_x_profiles", "star4", "lipped_scratch",
            "square_groove"]
FEATURE_SIZE = (72, 54)
#: The scenes whose views see vertical walls of H: square profiles, free ends off other grooves,
#: one groove's internal range cutting another's protrusion.
WALLED = {"fig7_isolated_end", "fig7_corner", "depths_crossing", "square_groove", "crossing_x_profiles", "star4",
          "protrude_dig_crossing"}

#: Views of the feature at the world origin (every catalogue scene puts it there): from above,
#: slightly tilted either way so that both walls of a groove are seen, and low.
CLOSE_VIEWS = {
    "above": ((0.002, 0.003, 0.07), 28.0),
    "left": ((-0.045, 0.012, 0.05), 30.0),
    "right": ((0.045, -0.01, 0.05), 30.0),
    "low": ((0.012, -0.07, 0.022), 30.0),
}


def close_view(scene, name, size=FEATURE_SIZE):
    from scenes.model import Camera

    position, fov = CLOSE_VIEWS[name]
    return Camera(name, position, (0.0, 0.0, 0.0), (0.0, 0.0, 1.0), fov, size)


def feature_views(scene):
    return [close_view(scene, name) for name in CLOSE_VIEWS] + \
           [replace(v, resolution=FEATURE_SIZE) for v in scene.views if v.name in ("oblique", "grazing")]


def seen_points(scene, frame):
    """(uvh (N, 3) groove space, world normal (N, 3), groove (N,)) of the pixels that see the surface."""
    hit = frame.hit.ravel()
    uvh = _to_groove(scene, frame.position)[hit]
    return uvh, frame.normal.reshape(-1, 3)[hit], frame.groove.ravel()[hit]


def off_the_first_hit(scene, frame, cam):
    """(uvh (N, 3), bad (N,) bool) of the pixels that see the surface: bad where the point is off
    H (walls included, to 1e-6) or some of H stands between it and the eye (64 samples)."""
    uvh, _, _ = seen_points(scene, frame)
    eye = scene.surface.to_groove(np.asarray(cam.position))
    s = np.linspace(0.0, 1.0, 65)[1:-1]
    t_top = np.clip((scene.h_max - uvh[:, 2]) / (eye[2] - uvh[:, 2]), 0.0, 1.0)
    samples = uvh[:, None, :] + (s[None, :, None] * t_top[:, None, None]) * (eye - uvh)[:, None, :]
    heights = height_field(scene, samples[..., :2].reshape(-1, 2)).reshape(samples.shape[:2])
    return uvh, ~(on_true_surface(scene, uvh) & np.all(samples[..., 2] >= heights - 1e-6, axis=1))


@pytest.mark.parametrize("name", FEATURES)
def test_visible_point_lies_on_the_height_oracle(gl, prepare, name):
    """Every pixel's point lies on H (walls included, to 1e-6) and nothing of H stands between it
    and the eye, on every view of the feature; and the views do see into the grooves."""
    scene = catalogue_scene(name)
    for cam in feature_views(scene):
        frame = prepare(scene).render(cam, scene.lights[0])
        uvh, bad = off_the_first_hit(scene, frame, cam)
        assert bad.mean() <= 2e-3, f"{cam.name}: {bad.sum()} of {bad.size} pixels not on the first hit of H"
        if cam.name == "above":
            assert uvh[:, 2].min() < scene.h_min / 2, f"{cam.name}: no pixel sees a groove's bottom"


def oracle_normal(scene, uv, step=2e-6):
    """(normal (N, 3) groove space (-H_u, -H_v, 1), smooth (N,)): central differences of H, and
    whether H is one plane across the stencil (one-sided differences agree: no crease or wall)."""
    h0 = height_field(scene, uv)
    grads, smooth = [], np.ones(len(uv), dtype=bool)
    for axis in (0, 1):
        offset = np.zeros(2)
        offset[axis] = step
        forward = (height_field(scene, uv + offset) - h0) / step
        backward = (h0 - height_field(scene, uv - offset)) / step
        smooth &= np.abs(forward - backward) <= 1e-6
        grads.append((forward + backward) / 2)
    return np.stack([-grads[0], -grads[1], np.ones(len(uv))], axis=1), smooth, h0


@pytest.mark.parametrize("name", FEATURES)
def test_normals_are_the_height_oracles(gl, prepare, name):
    """Off creases, a pixel on a face of H has H's normal (J^-T (-H_u, -H_v, 1), to 2e-3 rad); a
    pixel on a vertical wall of H has a horizontal normal facing the wall's low side (H there is
    below the point, behind it above)."""
    scene = catalogue_scene(name)
    jacobian = scene.surface.jacobian()
    walls_seen = 0
    for cam in feature_views(scene):
        frame = prepare(scene).render(cam, scene.lights[0])
        uvh, normal, _ = seen_points(scene, frame)
        n_g, smooth, h = oracle_normal(scene, uvh[:, :2])
        on_face = smooth & (np.abs(h - uvh[:, 2]) <= 1e-7)
        expected = n_g @ np.linalg.inv(jacobian)  # rows: J^-T n_g
        expected /= np.linalg.norm(expected, axis=1, keepdims=True)
        cos = np.sum(expected * normal, axis=1)
        wrong = on_face & (cos < np.cos(2e-3))
        assert wrong.sum() <= max(2, 1e-3 * on_face.sum()), \
            f"{cam.name}: {wrong.sum()} of {on_face.sum()} face pixels with another normal than H's (cos down to {cos[on_face].min():.4f})"
        # on a wall: the point lies strictly between H's values a little way either side
        n_wall = normal @ jacobian  # groove-space direction of the normal (rows: J^T n)
        across = n_wall[:, :2] / np.maximum(np.linalg.norm(n_wall[:, :2], axis=1, keepdims=True), 1e-30)
        step = 2e-5
        low = height_field(scene, uvh[:, :2] + step * across)
        high = height_field(scene, uvh[:, :2] - step * across)
        probe_lo, probe_hi = height_field(scene, uvh[:, :2] + [step, 0]), height_field(scene, uvh[:, :2] - [step, 0])
        probe_lo2, probe_hi2 = height_field(scene, uvh[:, :2] + [0, step]), height_field(scene, uvh[:, :2] - [0, step])
        around = np.stack([probe_lo, probe_hi, probe_lo2, probe_hi2])
        on_wall = (around.min(0) < uvh[:, 2] - 1e-5) & (around.max(0) > uvh[:, 2] + 1e-5) & \
                  (np.abs(h - uvh[:, 2]) > 1e-5)
        horizontal = np.abs(n_wall[:, 2] / np.linalg.norm(n_wall, axis=1)) <= 1e-3
        facing_out = (low <= uvh[:, 2] + 1e-7) & (high >= uvh[:, 2] - 1e-7)
        wrong_wall = on_wall & ~(horizontal & facing_out)
        assert wrong_wall.sum() <= max(2, 5e-3 * on_wall.sum()), \
            f"{cam.name}: {wrong_wall.sum()} of {on_wall.sum()} wall pixels with a normal that is not the wall's"
        walls_seen += on_wall.sum()
    if name in WALLED:
        assert walls_seen >= 5, "the views see no wall of a scene that has them"


def _square_pair(kind):
    """Two grooves whose faces coincide on a patch: square grooves of equal depth (catalogue
    square_groove's profile) crossing at right angles, or a T-junction whose ending groove
    (index 0) stops on the through groove's centre line (their floors coincide); or two
    flat-topped ridges (protrude_dig_crossing's) crossing (their tops coincide). Each must show
    groove 0 on the shared patch (the tie rule)."""
    from scenes.model import Groove, Path

    if kind == "ridges":
        scene = catalogue_scene("protrude_dig_crossing")
        grooves = (Groove("a", Path(((0.5, 0.3), (0.5, 0.7))), "ridge", "groove"),
                   Groove("b", Path(((0.3, 0.5), (0.7, 0.5))), "ridge", "red"))
        return replace(scene, name="ridges", grooves=grooves)
    scene = catalogue_scene("square_groove")
    if kind == "crossing":
        grooves = (Groove("a", Path(((0.5, 0.3), (0.5, 0.7))), "square", "groove"),
                   Groove("b", Path(((0.3, 0.5), (0.7, 0.5))), "square", "groove"))
    else:
        grooves = (Groove("ending", Path(((0.5, 0.3), (0.5, 0.5))), "square", "groove"),
                   Groove("through", Path(((0.3, 0.5), (0.7, 0.5))), "square", "groove"))
    return replace(scene, name=f"square_{kind}", grooves=grooves)


@pytest.mark.parametrize("kind", ["crossing", "t_junction", "ridges"])
def test_groove_seen_follows_the_tie_rule(gl, prepare, kind):
    """On the faces of H, the groove AOV is the oracle's (scenes.geometry.surface_groove: a
    subtraction beats the base, the base an addition, the lowest index among equals), and the
    shared floor is seen."""
    scene = _square_pair(kind)
    shared = 0
    for name in ("above", "left", "low"):
        # zoomed in on the shared patch (a few millimetres wide)
        frame = prepare(scene).render(replace(close_view(scene, name), fov_deg=10.0), scene.lights[0])
        uvh, _, groove = seen_points(scene, frame)
        _, smooth, h = oracle_normal(scene, uvh[:, :2])
        on_face = smooth & (np.abs(h - uvh[:, 2]) <= 1e-7)
        expected = surface_groove(scene, uvh[:, :2])
        wrong = on_face & (groove != expected)
        assert wrong.sum() <= max(2, 1e-3 * on_face.sum()), \
            f"{name}: {wrong.sum()} of {on_face.sum()} pixels show another groove than the tie rule's"
        # the patch both grooves share (each one's floor, or top, is at H there)
        half = 0.0035 if kind != "ridges" else 0.0009
        both = on_face & (np.abs(uvh[:, 0] - 0.5) < half) & (np.abs(uvh[:, 1] - 0.5) < half)
        shared += both.sum()
    assert shared > 100, "the views do not see the shared patch"


@pytest.mark.parametrize("name", ["v_groove", "lipped_scratch", "protrude_dig_crossing"])
def test_facets_shade_as_the_analytic_ggx(gl, prepare, name):
    """Each lit pixel off creases is one facet of H with a known normal: its radiance is the
    shading contract's (tests/analytic.py: Lambert + GGX, Smith G1, F = 1) for that normal, the
    material of the groove seen, and the point light, to 1e-4 of the peak."""
    scene = catalogue_scene(name)
    lamp = next(light for light in scene.lights if isinstance(light, PointLight))
    jacobian = scene.surface.jacobian()
    checked = 0
    for cam in [close_view(scene, "left"), close_view(scene, "right"), replace(scene.views[0], resolution=FEATURE_SIZE)]:
        frame = prepare(scene).render(cam, lamp)
        hit = frame.hit.ravel() & frame.lit.ravel()
        world = frame.position.reshape(-1, 3)[hit]
        uvh = scene.surface.to_groove(world)
        n_g, smooth, h = oracle_normal(scene, uvh[:, :2])
        on_face = smooth & (np.abs(h - uvh[:, 2]) <= 1e-7)
        normal = n_g @ np.linalg.inv(jacobian)
        groove = frame.groove.ravel()[hit]
        names = [scene.surface.material if g < 0 else scene.grooves[g].material for g in groove]
        irradiance, to_light = irradiance_and_direction(lamp, world)
        expected = np.zeros((len(world), 3))
        for material in set(names):
            mine = np.array([n == material for n in names])
            expected[mine] = shade(scene.materials[material], normal[mine], np.asarray(cam.position) - world[mine],
                                   to_light[mine], irradiance[mine])
        got = frame.radiance.reshape(-1, 3)[hit]
        err = np.abs(got - expected).max(axis=1)[on_face] / expected[on_face].max()
        assert (err > 1e-4).sum() <= 2, \
            f"{cam.name}: {(err > 1e-4).sum()} of {on_face.sum()} lit facet pixels off the analytic GGX (worst {err.max():.2e})"
        checked += on_face.sum()
    assert checked > 1000


def test_csg_keeps_no_array_per_fragment():
    """Issue 14: the CSG streams. Spans are formed anew in each pass over the cell's elements and
    judged on the fly, so the shader holds a few candidates and bounds in registers: no array
    (sized by the cell's capacity or otherwise) is declared or indexed in groove_csg.glsl, where
    the spans once lived in arrays of MAX_CELL_ELEMENTS x faces, in local memory on a GPU."""
    import re

    from realtime.shaders import SHADER_DIR

    source = (SHADER_DIR / "groove_csg.glsl").read_text()
    code = re.sub(r"//[^\n]*", "", re.sub(r"/\*.*?\*/", "", source, flags=re.S))
    assert "[" not in code and "]" not in code
    assert "void scan(" in code and "SurfaceHit top_of_solid(" in code
