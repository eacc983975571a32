"""Curved surfaces: the method's own error and the reference's, measured.

On a curved surface the shader works in the local linearisation of the surface at the base point
(docs/design.md, Surfaces); the true grooved surface curves away from it along the ray's path inside
the groove. That path is about ``depth * tan(view angle)`` long, so the height error it causes is
about ``(depth tan)^2 / (2 R)``: relative to the depth, proportional to the depth. Scaling a
profile uniformly by ``s`` must therefore shrink the relative error at least linearly in ``s``;
``sweep_depth`` measures it. ``reference_convergence`` measures the reference's own
discretisation error (its refine length against half of it) for comparison.

Both sides are rendered in center mode (one ray per pixel centre) so that per-pixel AOVs compare.
"""

from __future__ import annotations

import dataclasses
from dataclasses import replace

import numpy as np

import metrics
from groovebench.judge import geometric_agreement
from scenes.camera import base_angles, base_points, interior_mask
from scenes.geometry import element_footprint, groove_elements, periodic_copies
from scenes.model import Camera, Light, Profile, Scene

#: Pixels this close (surface uv) to a sphere's poles are left out (the frame degenerates there).
POLE_MARGIN = 0.01

#: The chosen error metric's threshold: a hit height differs when off by more than this fraction
#: of the (scaled) groove depth.
HEIGHT_TOL_OF_DEPTH = 1e-3


def scale_profiles(scene: Scene, s: float) -> Scene:
    """The scene with every profile scaled uniformly by ``s`` (``d`` and ``h``): same paths, same
    face classes, the same shapes ``s`` times as wide and deep."""
    profiles = {name: replace(p, points=tuple((d * s, h * s) for d, h in p.points))
                for name, p in scene.profiles.items()}
    return replace(scene, profiles=profiles, name=f"{scene.name}@s={s:g}")


def in_groove(scene: Scene, view: Camera, base=None) -> np.ndarray:
    """(H, W) bool: the pixel's base point lies in some groove element's footprint (``base``:
    the view's ``base_points`` if already cast)."""
    uv, hit = base if base is not None else base_points(scene.surface, view)
    xy = uv.reshape(-1, 2) * np.asarray(scene.surface.tiles, dtype=np.float64)
    pattern = xy - np.floor(xy)
    inside = np.zeros(len(pattern), dtype=bool)
    for e in periodic_copies(scene, groove_elements(scene)):
        inside |= element_footprint(e, pattern)[1]
    return inside.reshape(hit.shape) & hit


def interior_groove_mask(scene: Scene, view: Camera, light: Light, realtime, reference) -> np.ndarray:
    """In-groove pixels the shader hits, off the silhouette band (``metrics.silhouette_band``, as
    the comparisons judge it) and away from the poles."""
    base = base_points(scene.surface, view)
    view_deg, _ = base_angles(scene.surface, view, light, base)
    band = metrics.silhouette_band(base[1], view_deg, scene.grid.max_angle_deg, reference.hit)
    return (in_groove(scene, view, base) & interior_mask(scene.surface, view, POLE_MARGIN, base) & ~band
            & realtime.hit)


#: Two normals show the same facet within this angle (degrees), as the judge's
#: ``normal_agreement_deg`` (scenes/tolerances.py).
FACET_TOL_DEG = 1.0


def frame_errors(scene: Scene, realtime, reference, mask: np.ndarray) -> dict:
    """Disagreement of two center-mode frames over ``mask``: hit height (groove units and as a
    fraction of the scene's depth), visible normal, radiance."""
    depth = scene.h_max - scene.h_min
    h_rt = scene.surface.to_groove(realtime.position[mask])[:, 2]
    h_ref = scene.surface.to_groove(reference.position[mask])[:, 2]
    dh = np.abs(h_rt - h_ref) / depth
    angle = metrics.normal_angle_deg(realtime.normal[mask], reference.normal[mask])
    # Pixels on a facet edge see another facet when float32 rounding moves the edge past their
    # centre: a 74-degree normal error on one pixel of 2,562 doubled the mean normal error at
    # s = 1/8. The method's continuous error (the Jacobian at the base point) is measured where
    # both sides see the same facet; facet changes are counted apart (facet_off_pixels).
    same = angle <= FACET_TOL_DEG
    same_mask = mask.copy()
    same_mask[mask] = same
    return {
        "pixels": int(mask.sum()),
        "depth": float(depth),
        "height_rel_mean": float(dh.mean()),
        "height_rel_p90": float(np.percentile(dh, 90)),
        "height_off_fraction": float((dh > HEIGHT_TOL_OF_DEPTH).mean()),
        "normal_deg_mean": float(np.nanmean(angle)),
        "normal_deg_mean_same_facet": float(np.nanmean(angle[same])) if same.any() else float("nan"),
        "facet_off_fraction": float((~same).mean()),
        "facet_off_pixels": int((~same).sum()),
        "rel_rmse": metrics.rel_rmse(realtime.radiance, reference.radiance, mask),
        "rel_rmse_same_facet": metrics.rel_rmse(realtime.radiance, reference.radiance, same_mask)
        if same_mask.any() else float("nan"),
    }


def with_tessellation(scene: Scene, detail: tuple[int, int]) -> Scene:
    """The scene with its curved surface tessellated at ``detail`` for the rasteriser (the shader
    reads ``scene.surface.tessellate()``): a subclass of the surface's own class whose only change
    is that default, so the geometry, and the reference, are the same."""
    cls = type(scene.surface)
    base_tessellate = cls.tessellate
    sub = type(f"{cls.__name__}At{detail[0]}x{detail[1]}", (cls,),
               {"tessellate": lambda self, d=tuple(detail): base_tessellate(self, d)})
    # init fields only: a mesh surface's digest is computed, not passed
    fields = {f.name: getattr(scene.surface, f.name) for f in dataclasses.fields(cls) if f.init}
    return replace(scene, surface=sub(**fields))


#: The sweep's base mesh: fine enough that the rasterised base point's own error (on the Figure
#: 10 sphere at the 512 x 256 default: 8e-6 groove units, 0.6 % of the depth at s = 0.25, which
#: hid the method's error there) is 16x smaller; that error is measured on its own (surfaces.py).
SWEEP_TESSELLATION = (2048, 1024)


def sweep_depth(scene: Scene, scales=(1.0, 0.5, 0.25, 0.125), view: Camera | None = None,
                light: Light | None = None, shader=None,
                tessellation: tuple[int, int] | None = SWEEP_TESSELLATION) -> list[dict]:
    """Shader against reference on the scene with its profiles scaled by each ``s`` (same view),
    over the interior in-groove pixels (``interior_groove_mask``). One dict per scale: ``s`` plus
    ``frame_errors``. ``shader``: a technique (default: the registry's ``grooves``) to reuse (one GL context); ``tessellation``:
    the shader's base mesh (None: the surface's default)."""
    from realtime.techniques import create
    from reference.render import render_center

    view = view or scene.views[0]
    light = light or scene.lights[0]
    shader = shader or create("grooves")  # the depth / radius error is the paper's method's
    rows = []
    for s in scales:
        scaled = scale_profiles(scene, s)
        drawn = scaled if tessellation is None else with_tessellation(scaled, tessellation)
        realtime = shader.prepare(drawn).render(view, light)
        reference = render_center(scaled, view, light)
        mask = interior_groove_mask(scaled, view, light, realtime, reference)
        rows.append({"s": float(s), **frame_errors(scaled, realtime, reference, mask)})
    return rows


def log_slope(rows: list[dict], key: str) -> float:
    """Least-squares slope of log(row[key]) against log(row['s'])."""
    values = [r[key] for r in rows]
    if not all(v > 0 for v in values) or not all(r["s"] > 0 for r in rows):
        raise ValueError(f"{key}: a log-log slope needs positive values and scales, got {values}")
    s = np.log([r["s"] for r in rows])
    e = np.log(values)
    return float(np.polyfit(s, e, 1)[0])


def reference_convergence(scene: Scene, view: Camera | None = None, light: Light | None = None,
                          shader=None) -> dict:
    """The reference's own discretisation error against the method's: the reference at
    ``refine_length(scene)`` against itself at half that (``reference``), and the shader against
    the default reference (``method``), both as ``frame_errors`` over the interior pixels where
    all three hit (plus the facet/height agreement of ``groovebench.compare``'s tolerances)."""
    from realtime.techniques import create
    from reference.csg import refine_length
    from reference.render import render_center

    view = view or scene.views[0]
    light = light or scene.lights[0]
    shader = shader or create("grooves")
    coarse = render_center(scene, view, light)
    fine = render_center(scene, view, light, refine=refine_length(scene) / 2)
    realtime = shader.prepare(scene).render(view, light)
    view_deg, _ = base_angles(scene.surface, view, light)
    mask = (interior_mask(scene.surface, view, POLE_MARGIN) & coarse.hit & fine.hit & realtime.hit
            & (view_deg <= scene.grid.max_angle_deg))
    out = {"reference": frame_errors(scene, fine, coarse, mask), "method": frame_errors(scene, realtime, coarse, mask)}
    for key, other in (("reference", fine), ("method", realtime)):
        for name, agreement in _agreements(scene, view, other, coarse, mask).items():
            out[key][f"{name}_disagreement"] = 1.0 - agreement
    return out


def _agreements(scene: Scene, view: Camera, test, ref, mask) -> dict:
    """Facet and height agreement of ``test`` against ``ref``, judged as a comparison judges them."""
    agreements = geometric_agreement(scene, test, ref, mask, view.position)
    return {name: agreements[name].fraction for name in ("facet", "height")}
