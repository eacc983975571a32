"""Every technique shades the point where the pixel centre's exact ray meets the base surface.

The rasteriser interpolates world positions only near the pixel centre: on an NVIDIA H100 the
interpolated point lay up to 2.6e-5 m off the pixel's ray on the paper's house, and moved hit
heights on steep groove faces by 1e-4 groove units (reports/gpu/diagnosis/README.md). The
shaders now intersect the exact pixel ray with the rasterised triangle
(realtime/shaders/pixel_ray.glsl). llvmpipe's interpolation was within 3e-7 of the eye distance
before that change too, so on CI's machine these tests guard the property; on an NVIDIA GPU they
fail without it (run there: reports/gpu/diagnosis/README.md).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from scenes.camera import pixel_rays
from scenes.loader import load_scene
from tests.conftest import CATALOGUE

#: float32 world coordinates carry ~6e-8 of their size: measured 3.3e-7 at most on llvmpipe
RELATIVE_TOLERANCE = 1e-6


def _exact_base_points(view):
    """Pixel rays meeting the plane z = 0 (the catalogue's planes), float64."""
    eye, directions = pixel_rays(view)
    s = -eye[2] / directions[..., 2]
    return eye + s[..., None] * directions, s


@pytest.mark.parametrize("view_name", ["oblique", "grazing"])
def test_base_point_on_the_exact_pixel_ray(technique_name, prepare_technique, view_name):
    scene = load_scene(CATALOGUE / "flat.toml").with_resolution(96, 72)
    view = scene.view(view_name)
    frame = prepare_technique(technique_name, scene).render(view, scene.lights[0])
    exact, distance = _exact_base_points(view)
    hit = frame.hit & (distance > 0)
    assert hit.mean() > 0.5, "the view must see the plane"
    error = np.linalg.norm(frame.position[hit].astype(np.float64) - exact[hit], axis=-1) / distance[hit]
    assert error.max() <= RELATIVE_TOLERANCE, (
        f"{technique_name}: base point up to {error.max():.2e} of the eye distance off the pixel's ray "
        f"(p99 {np.percentile(error, 99):.2e})")


def test_groove_shader_base_point_on_the_exact_pixel_ray(gl_context):
    """The paper's shader with grooves: its base point (OUTPUT_BASE_POINT) on the exact ray too."""
    from realtime.groove_shader import GrooveShader

    scene = load_scene(CATALOGUE / "v_groove.toml").with_resolution(96, 72)
    view = scene.view("grazing")
    frame = GrooveShader(gl_context, {"OUTPUT_BASE_POINT": 1}).prepare(scene).render(view, scene.lights[0])
    exact, distance = _exact_base_points(view)
    hit = frame.hit & (distance > 0)
    error = np.linalg.norm(frame.position[hit].astype(np.float64) - exact[hit], axis=-1) / distance[hit]
    assert error.max() <= RELATIVE_TOLERANCE, f"base point up to {error.max():.2e} of the eye distance off"
