"""Grazing rays on curved surfaces against an independent truth: the reference's exact
visibility (``reference.exact``) on eye rays that graze a sphere's or a cylinder's silhouette and
under a light that grazes lipped grooves near a sphere's pole.

The truth marches the displaced surface itself: on a sphere or a cylinder ``N`` is radial, so a
point ``x`` is inside the grooved solid where its radial distance is below ``R + k H(u(x), v(x))``
(``scenes.geometry.height_field``, the exact height oracle): dense samples along the ray within
the shell of the groove layer, then bisection on the first sign change. Nothing of
``reference/`` is used.
"""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from scenes import load_scene
from scenes.camera import pixel_rays
from scenes.geometry import SHADOW_OFFSET, groove_elements, height_field, periodic_copies
from scenes.model import Camera, PointLight
from scenes.surfaces import Cylinder

PAPER = Path(__file__).resolve().parent.parent / "scenes" / "paper"

#: Truth's sampling step along a ray, metres: far below the smallest feature a grazing ray can
#: clip (the Figure 10 lips are 0.3 mm tall, 1 mm wide) and the reference's tolerance below.
STEP = 2e-6

#: Samples marched at a time.
CHUNK = 4096


def _radial(surface, x: np.ndarray) -> np.ndarray:
    if surface.kind == "sphere":
        return np.linalg.norm(x - np.asarray(surface.center), axis=-1)
    q = x - np.asarray(surface.base_center)
    return np.hypot(q[..., 0], q[..., 1])


def _shell(surface, o, d, radius):
    """``(t0, t1)`` where rays ``o + t d`` are within ``radius`` of the centre (sphere) or axis
    (cylinder); NaN where never."""
    centre = np.asarray(surface.center if surface.kind == "sphere" else surface.base_center)
    q = o - centre
    if surface.kind == "cylinder":
        q, d = q * [1, 1, 0], d * [1, 1, 0]
    a = np.sum(d * d, -1)
    b = np.sum(q * d, -1)
    disc = b * b - a * (np.sum(q * q, -1) - radius**2)
    root = np.sqrt(np.where(disc > 0, disc, np.nan))
    return (-b - root) / a, (-b + root) / a


class Truth:
    """The displaced surface ``P + k H N`` of a sphere or cylinder scene, by ray marching."""

    def __init__(self, scene):
        self.scene, self.surface = scene, scene.surface
        self.copies = periodic_copies(scene, groove_elements(scene))

    def inside(self, x: np.ndarray) -> np.ndarray:
        s = self.surface
        xyh = s.to_groove(x)
        h = height_field(self.scene, xyh[:, :2] - np.floor(xyh[:, :2]), self.copies)
        r = _radial(s, x)
        inside = (r < s.radius + s.height_scale * h) & (r > s.radius - s.thickness)
        if s.kind == "cylinder":
            inside &= (xyh[:, 1] >= 0) & (xyh[:, 1] <= s.tiles[1])
        return inside

    def first_hit(self, o: np.ndarray, d: np.ndarray, t_max: np.ndarray | None = None) -> np.ndarray:
        """t of each ray's first entry into the solid in (0, t_max) (inf: none); rays (N, 3)."""
        s, scene = self.surface, self.scene
        o = np.broadcast_to(o, d.shape)
        t_max = np.full(len(d), np.inf) if t_max is None else t_max
        top = s.radius + s.height_scale * scene.h_max
        t0, t1 = _shell(s, o, d, top * (1 + 1e-9))
        out = np.full(len(d), np.inf)
        for i in np.flatnonzero(np.isfinite(t0)):
            lo, hi = max(t0[i], 0.0), min(t1[i], t_max[i])
            if hi <= lo:
                continue
            t_all = np.arange(lo, hi + STEP, STEP)
            t_all = t_all[t_all < hi]
            # in chunks, front to back, up to the first sample inside
            for c in range(0, len(t_all), CHUNK):
                t = t_all[max(c - 1, 0):c + CHUNK]
                first = np.flatnonzero(self.inside(o[i] + t[:, None] * d[i]))
                if len(first):
                    break
            else:
                continue
            k = first[0]
            if k == 0:  # the ray starts inside (a shadow ray's start is off the surface: never)
                out[i] = t[0]
                continue
            a, b = t[k - 1], t[k]
            for _ in range(40):
                m = 0.5 * (a + b)
                if self.inside((o[i] + m * d[i])[None])[0]:
                    b = m
                else:
                    a = m
            out[i] = b
        return out


def fig10(name: str):
    return load_scene(PAPER / f"{name}.toml")


def _cylinder_scene():
    """Figure 10's top grooves (rings around u, one lipped) on a cylinder of its radius."""
    base = fig10("fig10_top")
    s = base.surface
    # height_scale = length: a groove unit of height is a groove unit across v, as on the sphere
    cyl = Cylinder((0.0, 0.0, -0.1), s.radius, 0.2, 0.2, s.material, thickness=s.thickness)
    views = (Camera("above", (0.25, -0.2, 0.12), (0.0, 0.0, 0.0), (0.0, 0.0, 1.0), 40.0, (160, 120)),)
    return replace(base, surface=cyl, views=views)


def grazing_rays(scene, view: Camera, band: float = 2e-4):
    """``(origin, directions (N, 3), pixel indices)`` of the view's pixel rays that pass within
    ``band`` metres of the groove layer's shell from outside or below (the silhouette)."""
    s = scene.surface
    origin, dirs = pixel_rays(view)
    d = dirs.reshape(-1, 3)
    centre = np.asarray(s.center if s.kind == "sphere" else s.base_center)
    q = np.asarray(origin) - centre
    if s.kind == "cylinder":
        q, dd = q * [1, 1, 0], d * [1, 1, 0]
        dd_n = dd / np.linalg.norm(dd, axis=1, keepdims=True)
    else:
        dd_n = d
    closest = np.linalg.norm(q[None] - np.sum(q * dd_n, -1)[:, None] * dd_n, axis=-1)
    lo = s.radius + s.height_scale * scene.h_min - band
    hi = s.radius + s.height_scale * scene.h_max + band
    pick = np.flatnonzero((closest >= lo) & (closest <= hi))
    return np.asarray(origin, dtype=np.float64), d[pick], pick


def _pole_scene():
    """Figure 10's sphere with lipped rings near the north pole (v = 0.85, 0.9: 27 and 18 degrees
    from it) under a point light 10 degrees above the horizon, far away: its terminator crosses
    the rings, so light rays graze lips and the surface beside them."""
    base = fig10("fig10_top")
    lipped = base.grooves[1]
    grooves = tuple(replace(lipped, name=f"ring{i}", path=replace(lipped.path, points=((-0.1, v), (1.1, v)))) for i, v in enumerate((0.85, 0.9)))
    elevation = np.radians(10.0)
    light = PointLight("grazing", tuple(20.0 * np.array([np.cos(elevation), 0.0, np.sin(elevation)])),
                       (2000.0, 2000.0, 2000.0))
    view = Camera("pole", (0.16, -0.1, 0.26), (0.0, 0.0, 0.08), (0.0, 0.0, 1.0), 30.0, (160, 120))
    return replace(base, name="pole_lips", grooves=grooves, lights=(light,), views=(view,))


def _reference_trace(scene, origin, dirs):
    """The reference's ``trace`` (exact visibility) of rays under the scene's first light."""
    from reference.mitsuba_scene import bsdf_dict, exact_visibility, mi, mitsuba_scene
    from reference.render import trace

    exact = exact_visibility(scene)
    bsdfs = [mi.load_dict(bsdf_dict(scene.materials[name])) for name in exact.mesh.material_names]
    return trace(mitsuba_scene(scene), origin, dirs, scene.lights[0], scene.surface.height_scale,
                 surface=scene.surface, exact=exact, bsdfs=bsdfs)


#: The reference's hit points agree with the truth to ~2e-9 m on these rays; a face left out of
#: the search put them 0.5-2.3 mm off (or missed), so anything above this is that.
POSITION_TOL = 1e-8

GRAZING_CASES = [
    pytest.param(lambda: fig10("fig10_top"), "front", (96, 72), id="fig10_top-front"),
    pytest.param(lambda: fig10("fig10_top"), "top", (96, 72), id="fig10_top-top"),
    pytest.param(lambda: fig10("fig10_top"), "closeup", (96, 72), id="fig10_top-closeup"),
    pytest.param(lambda: fig10("fig10_bottom_left"), "panel", (160, 120), id="fig10_bottom_left-panel"),
    pytest.param(lambda: fig10("fig10_bottom_right"), "middle", (96, 72), id="fig10_bottom_right-middle"),
    pytest.param(lambda: fig10("fig10_bottom_right"), "closeup", (96, 72), id="fig10_bottom_right-closeup"),
    pytest.param(_cylinder_scene, "above", (160, 120), id="cylinder-above"),
]


@pytest.mark.parametrize("make, view_name, resolution", GRAZING_CASES)
def test_grazing_eye_rays_meet_the_true_surface(make, view_name, resolution):
    """Pixel rays through the silhouette band (within 0.2 mm of the groove layer's shell): the
    reference hits exactly where the marched truth does, or both miss. Before the band search
    each of these views had one or two such pixels 0.9-2.3 mm off (the ray's exit, a face's
    centroid) or missed: a true hit on a face the candidates left out."""
    scene = make()
    view = replace(scene.view(view_name), resolution=resolution)
    origin, dirs, pixel = grazing_rays(scene, view)
    assert len(dirs) > 50
    out = _reference_trace(scene, origin, dirs)
    t_true = Truth(scene).first_hit(origin, dirs)
    hit = np.isfinite(t_true)
    assert hit.any() and (~hit).any(), "the band should straddle the silhouette"
    differ = pixel[out["hit"] != hit]
    assert len(differ) == 0, f"hit or miss unlike the truth at pixels {differ.tolist()}"
    p_true = origin + np.where(hit, t_true, 0.0)[:, None] * dirs
    err = np.linalg.norm(out["position"][hit] - p_true[hit], axis=1)
    assert err.max() < POSITION_TOL, f"{np.sum(err >= POSITION_TOL)} pixels off by up to {err.max():.3g} m"


def test_grazing_light_shadows_as_the_true_surface():
    """Lipped rings near the pole under a light 10 degrees above the horizon: every pixel whose
    light ray the reference blocks (of those facing the light) is blocked on the marched truth
    from the same start, and the other way round. Before, a light ray that met the chord of its
    own face just behind its start (t = -5e-6) was kept as a blocker: 34 falsely shadowed
    pixels of this view (94 at 160 x 120)."""
    from reference.render import MIN_OFFSET_OF_COORDINATE

    scene = _pole_scene()
    view = replace(scene.views[0], resolution=(96, 72))
    light = scene.lights[0]
    origin, dirs = pixel_rays(view)
    out = _reference_trace(scene, origin, dirs.reshape(-1, 3))
    p, n = np.where(out["hit"][:, None], out["position"], 0.0), out["normal"]
    to_light = np.asarray(light.position) - p
    wo = to_light / np.linalg.norm(to_light, axis=1, keepdims=True)
    towards = out["hit"] & (np.sum(n * wo, axis=1) > 0)
    # the reference's own start point (reference.render.trace_exact), so that only the blocker
    # search is compared
    offset = np.maximum(SHADOW_OFFSET * scene.surface.height_scale, MIN_OFFSET_OF_COORDINATE * np.max(np.abs(p), axis=1))
    start = (p + offset[:, None] * n)[towards]
    s_max = np.linalg.norm(np.asarray(light.position) - start, axis=1) * (1.0 - 1e-6)
    blocked_true = np.isfinite(Truth(scene).first_hit(start, wo[towards], s_max))
    blocked_ref = ~out["lit"][towards]
    assert towards.sum() > 2000 and blocked_true.sum() > 20, "the light should graze and cast shadows"
    false_shadow, false_lit = np.sum(blocked_ref & ~blocked_true), np.sum(~blocked_ref & blocked_true)
    assert false_shadow == 0 and false_lit == 0, (false_shadow, false_lit)


def _bent_mesh_scene(tmp_path):
    from tests.conftest import catalogue_scene
    from tests.test_mesh_surface import bent_mesh, mesh_scene

    return mesh_scene(catalogue_scene("star4"), bent_mesh(tmp_path, columns=12))


#: Largest bound over largest deviation seen, measured: 9.1 (sphere: the bound ignores that
#: faces near the poles are shorter in world), 5.0 (cylinder), 12.7 (bent mesh: one turning rate,
#: the fold's, for the whole mesh). The band search's cost grows with it, not its soundness.
@pytest.mark.parametrize("make, slack", [pytest.param(lambda _: fig10("fig10_top"), 15, id="sphere"),
                                         pytest.param(lambda _: _cylinder_scene(), 15, id="cylinder"),
                                         pytest.param(_bent_mesh_scene, 20, id="bent-mesh")])
def test_deviation_bound_holds_on_every_face(make, slack, tmp_path):
    """``reference.exact.deviation_bound``, which makes the band search sound: at 12 points of
    every face the warped face lies within the bound of its chord's interpolation, and the
    bound is not vacuous (its largest value is within ``slack`` of the largest deviation seen)."""
    from reference.csg import grooved_mesh
    from reference.exact import deviation_bound

    scene = make(tmp_path)
    assert not scene.surface.piecewise_affine
    mesh = grooved_mesh(scene)
    tris = mesh.groove_vertices[mesh.faces]
    bound = deviation_bound(scene.surface, tris)
    rng = np.random.default_rng(0)
    worst = np.zeros(len(tris))
    for _ in range(12):
        w = rng.dirichlet((1.0, 1.0, 1.0), size=len(tris))
        true = scene.surface.to_world(np.einsum("fk,fki->fi", w, tris))
        chord = np.einsum("fk,fki->fi", w, mesh.vertices[mesh.faces])
        worst = np.maximum(worst, np.linalg.norm(true - chord, axis=1))
    assert np.all(worst <= bound * (1 + 1e-9) + 1e-15), np.max(worst - bound)
    assert bound.max() < slack * worst.max(), bound.max() / worst.max()
