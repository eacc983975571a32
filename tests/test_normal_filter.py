"""The normal map's ``filter`` (realtime/bake.py: FILTERS) of normal_map, pom and relief: read at
the point ("point", level 0's texel) a hit on the true visible point gets the true facet's normal,
as center mode's point-sampled truth has it; trilinearly filtered over the pixel's footprint (as a
game ships it) it gets an average of the facets the footprint covers, which center mode must not
judge point by point. And the parameter is refused, in the registry's words, for any other word."""

from __future__ import annotations

import numpy as np
import pytest

import metrics
from groovebench.compare import Settings, render_case
from groovebench.judge import judge_pixels
from realtime.techniques import TechniqueParameterError, create, parse_spec
from scenes.camera import base_points
from scenes.errors import GroovebenchError
from tests.conftest import catalogue_scene

SIZE = (96, 72)
#: Groove units: a hit this close to the reference's point is the true visible point (the
#: brief's measure; pom's 10 halvings of a 0.003-deep band leave 3e-6 in height).
TRUE_POINT = 1e-4


@pytest.fixture(scope="module")
def v_oblique():
    scene = catalogue_scene("v_groove").with_resolution(*SIZE)
    return scene, scene.view("oblique"), scene.light("key")


def _true_point_normals(gl_context, case, name, filter_):
    """(pixels where the technique's hit is the true visible point on a groove, of them those whose
    normal is over normal_agreement_deg off the reference's)."""
    scene, view, light = case
    rendered = render_case(scene, create(name, gl_context, filter=filter_).prepare(scene), view, light,
                           Settings(size=SIZE, timing_frames=0))
    ref, rt = rendered.reference, rendered.realtime
    judged = judge_pixels(scene, view, light, base_points(scene.surface, view), None).mask
    on_groove = judged & ref.hit & rt.hit & (ref.groove >= 0)
    apart = np.linalg.norm(scene.surface.to_groove(np.nan_to_num(ref.position))
                           - scene.surface.to_groove(np.nan_to_num(rt.position)), axis=-1)
    true_point = on_groove & (apart <= TRUE_POINT)
    angle = metrics.normal_angle_deg(rt.normal, ref.normal)
    off = true_point & ~(angle <= scene.tolerance("normal_agreement_deg").value)
    return int(true_point.sum()), int(off.sum())


@pytest.mark.parametrize("name", ("pom", "relief"))
def test_a_true_hit_read_at_the_point_has_the_true_normal_and_filtered_has_not(gl_context, v_oblique, name):
    """v_groove oblique at 96 x 72: both march to the true point on 334 of the V's 414 judged
    pixels. Read at the point, 0 of those 334 normals are over 1 degree off (a texel lying in one
    face holds its normal exactly; only texels a facet edge crosses are off, a band 1/1024 of a
    unit wide): at most 2 % may be. Trilinearly filtered, 163 of 334 are (a pixel's footprint here
    spans several of the 1024 texels per unit, and the mip level averages the V's two facets near
    its centre line): at least 25 % must be, or the case no longer shows what filtering does."""
    seen, off_point = _true_point_normals(gl_context, v_oblique, name, "point")
    seen_again, off_filtered = _true_point_normals(gl_context, v_oblique, name, "trilinear")
    assert seen == seen_again and seen >= 200, seen  # the same hits: only the normal's read differs
    assert off_point <= 0.02 * seen, (off_point, seen)
    assert off_filtered >= 0.25 * seen, (off_filtered, seen)


@pytest.mark.parametrize("name", ("normal_map", "pom", "relief"))
def test_filter_takes_its_words_only(gl_context, name):
    assert create(name, gl_context).filter == "point"  # center mode's truth is a point sample
    message = f"technique '{name}': parameter filter: expected one of its choices, got 'bilinear'; known: point, trilinear"
    with pytest.raises(TechniqueParameterError) as raised:
        create(name, gl_context, filter="bilinear")
    assert str(raised.value) == message
    with pytest.raises(TechniqueParameterError, match="known: point, trilinear"):
        parse_spec(f"{name}:filter=nearest")
    assert parse_spec(f"{name}:filter=trilinear").kwargs == {"filter": "trilinear"}


def test_anisotropy_is_refused_where_nothing_is_filtered(gl_context):
    """Anisotropic filtering shapes the trilinear read's footprint; a texel fetched at the point has
    none, so a setting other than 1 there would be recorded and never used."""
    assert create("normal_map", gl_context, filter="trilinear", anisotropy=4.0).anisotropy == 4.0
    with pytest.raises(GroovebenchError, match="normal_map: anisotropy: filters the trilinear read only; "
                                               "with filter=point it must be 1, got 4.0"):
        create("normal_map", gl_context, anisotropy=4.0)
