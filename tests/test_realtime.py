"""The groove shader against analytic truth: the shading formula and the height oracle."""

from dataclasses import replace

import numpy as np
import pytest

from scenes.camera import base_points, pixel_rays
from scenes.geometry import height_field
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
