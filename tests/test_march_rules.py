"""The height-map techniques' march rules, observed in their output (realtime/pom.py,
shaders/height_map.glsl: march_count, refine).

With ``refine_steps`` = r, pom's eye-ray hit is the midpoint of the last bracket of r halvings of
the linear step that first lands on or below the map's surface: its height lies on the lattice
``top - (j + 1/2) band / (n 2^r)`` exactly, where ``n = ceil(mix(max_steps, min_steps, cos))`` is
the step count for the ray at angle ``acos(cos)`` to the base normal (max_steps at grazing, min_steps
head-on). The lattice is fine enough (band / n / 2^r >= 1.9e-5 groove units) against the
float32 position AOV (about 1e-7 here) to tell one n from another on every pixel: the swapped rule
(grazing rays get the fewest steps) puts no pixel on its lattice, an off-by-one in the halvings
none either.
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import catalogue_scene

MIN_STEPS, MAX_STEPS = 2, 40


def _lattice_fit(scene, frame, eye, refine_steps, rule):
    """Fraction of the pixels seeing into the groove whose hit height lies on the lattice of
    ``rule(cos) -> n`` (and the number of those pixels, and their cosines)."""
    p = frame.position[frame.hit].astype(np.float64)
    h = scene.surface.to_groove(p)[:, 2]
    d = p - np.asarray(eye, dtype=np.float64)  # the hit lies on the pixel's ray from the eye
    cos = np.abs(d[:, 2]) / np.linalg.norm(d, axis=1)  # the plane's normal is +z
    top, band = scene.h_max, scene.h_max - scene.h_min
    inside = h < top - 1e-6
    q = (top - h[inside]) * rule(cos[inside]) * 2 ** refine_steps / band + 0.5
    return float(np.mean(np.abs(q - np.round(q)) < 0.02)), int(inside.sum()), cos[inside]


def _real(cos):
    return np.ceil(MAX_STEPS + (MIN_STEPS - MAX_STEPS) * cos)


def _swapped(cos):
    return np.ceil(MIN_STEPS + (MAX_STEPS - MIN_STEPS) * cos)


@pytest.mark.parametrize("refine_steps", [0, 2])
def test_pom_takes_more_linear_steps_the_more_grazing_the_ray(gl, prepare_technique, refine_steps):
    """v_groove at 64 x 48, oblique (cos 0.60-0.93) and grazing (cos 0.10-0.51) views: every pixel
    seeing into the V has its hit on the lattice of n = ceil(mix(40, 2, cos)) steps refined
    ``refine_steps`` times, and none on that of the swapped rule; the grazing view's rays take
    more steps (up to 36) than the oblique view's (at most 17)."""
    scene = catalogue_scene("v_groove").with_resolution(64, 48)
    prepared = prepare_technique("pom", scene, resolution=256, min_steps=MIN_STEPS, max_steps=MAX_STEPS,
                                 refine_steps=refine_steps)
    steps = {}
    for view in ("oblique", "grazing"):
        cam = scene.view(view)
        frame = prepared.render(cam, scene.light("key"))
        fit, n, cos = _lattice_fit(scene, frame, cam.position, refine_steps, _real)
        assert n >= 100, (view, n)
        assert fit == 1.0, (view, fit)
        swapped, _, _ = _lattice_fit(scene, frame, cam.position, refine_steps, _swapped)
        assert swapped < 0.2, (view, swapped)
        steps[view] = _real(cos)
    assert steps["grazing"].max() > steps["oblique"].max() and steps["grazing"].min() >= steps["oblique"].max()


def test_pom_at_grazing_takes_max_steps_and_head_on_min_steps(gl, prepare_technique):
    """The rule's two ends, on the lattice: with min_steps = max_steps = n every ray takes n steps
    (the oblique view's hits all on the lattice of n = 5 and of n = 5 only, not of 6); with
    max_steps raised to 64, the grazing view's rays into the V (cos 0.30-0.31) move onto the lattice
    of 46-47 steps."""
    scene = catalogue_scene("v_groove").with_resolution(64, 48)
    cam = scene.view("grazing")
    fixed = prepare_technique("pom", scene, resolution=256, min_steps=5, max_steps=5, refine_steps=0)
    frame = fixed.render(cam, scene.light("key"))
    fit5, n, _ = _lattice_fit(scene, frame, cam.position, 0, lambda c: np.full_like(c, 5.0))
    fit6, _, _ = _lattice_fit(scene, frame, cam.position, 0, lambda c: np.full_like(c, 6.0))
    assert n >= 100 and fit5 == 1.0 and fit6 < 0.5, (fit5, fit6)
    wide = prepare_technique("pom", scene, resolution=256, min_steps=5, max_steps=64, refine_steps=0)
    frame = wide.render(cam, scene.light("key"))
    rule = lambda c: np.ceil(64 + (5 - 64) * c)  # noqa: E731
    fit, _, cos = _lattice_fit(scene, frame, cam.position, 0, rule)
    assert fit == 1.0 and (rule(cos) >= 45).sum() >= 20


# --- world normals are covectors; a point light falls off as 1/r^2 on curved surfaces too -------

def _stretched_v_groove():
    """v_groove with height_scale 0.3: a groove-space height unit is 0.3 m, so groove space is
    not world space up to a rotation and scale: a normal (a covector) maps by J^-T, a direction by
    J, and the two differ (face slopes dz/dy 0.225 world vs 2.5 for the vector mapping)."""
    from dataclasses import replace

    base = catalogue_scene("v_groove").with_resolution(64, 48)
    return replace(base, surface=replace(base.surface, height_scale=0.3))


def test_every_technique_maps_the_facet_normal_as_a_covector(gl, prepare_technique, technique_name):
    """The V's faces (groove-space gradient (0, -+0.75, 1)) seen by every technique on a plane with
    height_scale 0.3: the world normal's |n_y / n_z| is 0.75 x 0.3 = 0.225 (the covector's J^-T
    (0, -+0.75, 1) = (0, -+0.75, 1 / 0.3)), not 0.75 / 0.3 = 2.5 (J times it, a vector's mapping).
    The groove shader's exact faces: every face pixel within 1 degree; the height-map and
    normal-map techniques' filtered maps: none steeper, the 90th percentile within 5 %."""
    scene = _stretched_v_groove()
    if technique_name == "plain":
        pytest.skip("the plain technique draws no grooves")
    prepared = prepare_technique(technique_name, scene)
    frame = prepared.render(scene.view("oblique"), scene.light("key"))
    n = frame.normal[frame.hit].astype(np.float64)
    face = np.abs(n[:, 1]) > 0.05
    assert face.sum() >= 30, face.sum()
    ratio = np.abs(n[face, 1] / n[face, 2])
    want = 0.75 * 0.3
    if technique_name == "grooves":
        angle = np.degrees(np.abs(np.arctan(ratio) - np.arctan(want)))
        assert angle.max() < 1.0, angle.max()
    # filtered maps blend the two faces (and the base) near the V's bottom and edges: lower ratios;
    # none is steeper than the face, and the steepest tenth are the face's
    assert ratio.max() < 1.05 * want and np.percentile(ratio, 90) == pytest.approx(want, rel=0.05), \
        np.percentile(ratio, [10, 50, 90, 100])


def test_a_point_light_falls_off_as_the_inverse_square_on_a_curved_surface(gl, prepare, tmp_path):
    """paper fig10_top (a cylinder), front view, its point light at (0.4, -0.1, 0.3) (about 0.5 from
    the surface) and at 4x that position with 16x the intensity (about 2): the curved reference
    (reference/render.py: trace_exact) and the groove shader agree within the bounds at both
    distances (under a 1/r falloff on either side they would differ by 2x at one distance
    and by 0.5x at the other; at distance 1 the two falloffs agree, so 1 alone proves nothing)."""
    from dataclasses import replace

    from groovebench.compare import Settings, render_case
    from groovebench.judge import check_record, judge_case
    from scenes import load_scene
    from scenes.model import PointLight
    from tests.conftest import ROOT

    scene = load_scene(ROOT / "scenes" / "paper" / "fig10_top.toml").with_resolution(64, 48)
    key = scene.light("key")
    assert isinstance(key, PointLight)
    far = PointLight("far", tuple(4 * np.asarray(key.position)), tuple(16 * np.asarray(key.intensity)))
    scene = replace(scene, lights=(key, far))
    settings = Settings(size=(64, 48), timing_frames=0)
    prepared = prepare(scene)
    for light in (key, far):
        rendered = render_case(scene, prepared, scene.view("front"), light, settings)
        record = judge_case(rendered, prepared, settings).record
        assert record["judged_pixels"] > 500
        assert check_record(scene, record) == [], (light.name, check_record(scene, record))
        assert record["rel_rmse"] < 0.05, (light.name, record["rel_rmse"])
