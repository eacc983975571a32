"""Reference renders: the project's own pixel-centre rays traced through Mitsuba with drjit
(radiance and AOVs), Mitsuba's sensor at the pixel centres (to prove the two conventions equal),
and box-filtered pixel-area averages.
"""

from __future__ import annotations

import time

import numpy as np

from reference.mitsuba_scene import dr, mi, mitsuba_scene, mitsuba_shapes, versions
from scenes.camera import pixel_rays
from scenes.frames import Frame
from scenes.model import Camera, DirectionalLight, Light, PointLight, Scene


def _vec(a: np.ndarray, cls=None):
    cls = cls or mi.Vector3f
    a = np.asarray(a, dtype=np.float32).reshape(-1, 3)
    return cls(mi.Float(a[:, 0]), mi.Float(a[:, 1]), mi.Float(a[:, 2]))


def _np3(v) -> np.ndarray:
    return np.stack([np.asarray(v.x), np.asarray(v.y), np.asarray(v.z)], axis=-1).astype(np.float64)


def _build_s(scene: Scene) -> float:
    return mitsuba_shapes(scene)[0].build_s


#: Shadow rays start this far off the surface along its normal, in groove units (times the
#: surface's height scale in world units): the contract the shader shares (docs/shading.md).
#: Mitsuba's own spawn_ray offsets by RayEpsilon * (1 + |p|), about 9e-5 scene units: 3 % of a
#: 3 mm groove's depth in a 1 m scene, which lit points whose light ray truly grazes a rim.
SHADOW_OFFSET = 1e-6
#: ... but never fewer than ~16 float32 ulps of the coordinates, against self-intersection.
MIN_OFFSET_OF_COORDINATE = 1e-6


def _shadow_origin(si, height_scale: float):
    offset = dr.maximum(SHADOW_OFFSET * height_scale, MIN_OFFSET_OF_COORDINATE * dr.max(dr.abs(si.p)))
    return si.p + si.n * offset


def trace(mscene, origins: np.ndarray, directions: np.ndarray, light: Light, height_scale: float = 1.0) -> dict[str, np.ndarray]:
    """Shade rays (N, 3) world space under a delta light: radiance and AOVs per ray (numpy).

    ``height_scale``: world length of a groove unit (the shadow rays' offset is given in those)."""
    n = len(directions)
    o = np.broadcast_to(np.asarray(origins, dtype=np.float64), (n, 3))
    ray = mi.Ray3f(_vec(o, mi.Point3f), _vec(directions))
    si = mscene.ray_intersect(ray)
    valid = si.is_valid()
    if isinstance(light, PointLight):
        light_pos = mi.Point3f(*[float(x) for x in light.position])
        to_light = light_pos - si.p
        dist2 = dr.squared_norm(to_light)
        wo = dr.normalize(to_light)
        start = _shadow_origin(si, height_scale)
        shadow_ray = mi.Ray3f(start, light_pos - start, 1.0 - 1e-6)
        incident = mi.Color3f(*[float(x) for x in light.intensity]) / dist2
    elif isinstance(light, DirectionalLight):
        wo = -dr.normalize(mi.Vector3f(*[float(x) for x in light.direction]))
        shadow_ray = mi.Ray3f(_shadow_origin(si, height_scale), wo)
        incident = mi.Color3f(*[float(x) for x in light.irradiance])
    else:
        raise TypeError(f"unknown light type {type(light).__name__}")
    lit = valid & (dr.dot(si.n, wo) > 0) & ~mscene.ray_test(shadow_ray, valid)
    bsdf = si.bsdf(ray)
    value = bsdf.eval(mi.BSDFContext(), si, si.to_local(wo), lit)
    radiance = dr.select(lit, value * incident, 0.0)
    hit = np.asarray(valid, dtype=bool)
    groove = np.asarray(si.shape.eval_attribute_1("face_groove", si, valid), dtype=np.float64)
    groove = np.where(hit, np.rint(groove).astype(np.int32) - 1, -1)
    position = np.where(hit[:, None], _np3(si.p), np.nan)
    normal = _np3(si.n)
    # Renormalised in double: float32 components put arccos-based angle checks off by ~0.02 deg.
    normal = np.where(hit[:, None], normal / np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-30), 0.0)
    return {"radiance": _np3(radiance), "hit": hit, "position": position, "normal": normal,
            "lit": np.asarray(lit, dtype=bool), "groove": groove, "t": np.where(hit, np.asarray(si.t, dtype=np.float64), np.inf)}


def render_center(scene: Scene, view: Camera, light: Light) -> Frame:
    """One ray per exact pixel centre (``scenes.camera.pixel_rays``), radiance plus AOVs."""
    mscene = mitsuba_scene(scene)
    t0 = time.perf_counter()
    origin, dirs = pixel_rays(view)
    h, w = dirs.shape[:2]
    out = trace(mscene, origin, dirs.reshape(-1, 3), light, height_scale=scene.surface.height_scale)
    render_s = time.perf_counter() - t0
    return Frame(
        radiance=out["radiance"].reshape(h, w, 3).astype(np.float32),
        samples=1,
        hit=out["hit"].reshape(h, w),
        position=out["position"].reshape(h, w, 3),
        normal=out["normal"].reshape(h, w, 3),
        lit=out["lit"].reshape(h, w),
        groove=out["groove"].reshape(h, w),
        timings={"render_s": render_s, "build_s": _build_s(scene)},
        info={**versions(), "mode": "center", "method": "own rays"},
    )


def _render_sensor(scene: Scene, view: Camera, light: Light, spp: int, jitter: bool, seed: int, mode: str) -> Frame:
    mscene = mitsuba_scene(scene, view, light, spp=spp, jitter=jitter, seed=seed)
    t0 = time.perf_counter()
    image = np.asarray(mi.render(mscene, seed=seed), dtype=np.float32)
    render_s = time.perf_counter() - t0
    return Frame(
        radiance=image[..., :3].copy(),
        samples=spp,
        timings={"render_s": render_s, "build_s": _build_s(scene)},
        info={**versions(), "mode": mode, "method": "mitsuba sensor", "integrator": "direct",
              "sampler": "stratified", "jitter": str(jitter), "seed": str(seed)},
    )


def render_area(scene: Scene, view: Camera, light: Light, spp: int, seed: int = 0) -> Frame:
    """The pixel-area average: box filter, jittered stratified sampling with ``spp`` (a square) samples."""
    k = int(round(spp ** 0.5))
    if spp < 1 or k * k != spp:
        raise ValueError(f"spp must be a square number >= 1 (stratified sampling), got {spp}")
    return _render_sensor(scene, view, light, spp, True, seed, "area")


def render_center_sensor(scene: Scene, view: Camera, light: Light) -> Frame:
    """Mitsuba's own sensor with one unjittered sample per pixel: radiance at the pixel centres."""
    return _render_sensor(scene, view, light, 1, False, 0, "center")
