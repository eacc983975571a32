"""The scene model as a Mitsuba 3 scene: one face-normal mesh per material, the shading contract's
BSDF, delta lights and a pinhole sensor at the project's pixel convention.
"""

from __future__ import annotations

import hashlib
from dataclasses import replace

import numpy as np

from reference.variant import select_variant

select_variant()

import drjit as dr  # noqa: E402  (mitsuba must come after select_variant)
import mitsuba as mi  # noqa: E402

from reference.csg import GroovedMesh, grooved_mesh  # noqa: E402
from scenes.model import Camera, DirectionalLight, Light, Material, PointLight, Scene  # noqa: E402

_GEOMETRY_CACHE: dict[str, tuple[GroovedMesh, list]] = {}


def _rgb(value: list[float]) -> dict:
    # Doubled reflectances can exceed 1, which Mitsuba's reflectance spectra reject unless unbounded.
    return {"type": "srgb", "color": value, "unbounded": True}


def bsdf_dict(material: Material) -> dict:
    """``albedo/pi + specular D G1(wi) G1(wo) / (4 cos_i cos_o)``, F = 1, as a Mitsuba dict.

    ``blendbsdf`` is ``(1-w) f0 + w f1``: with ``w = 0.5`` and both reflectances doubled it is the
    plain sum. ``roughconductor`` without ``material`` has F = 1 (DESIGN.md, Environment facts).
    """
    albedo = [float(a) for a in material.albedo]
    specular = [float(s) for s in material.specular]
    if not any(specular):
        return {"type": "diffuse", "reflectance": {"type": "rgb", "value": albedo}}
    return {
        "type": "blendbsdf",
        "weight": 0.5,
        "diffuse": {"type": "diffuse", "reflectance": _rgb([2 * a for a in albedo])},
        "specular": {
            "type": "roughconductor",
            "distribution": "ggx",
            "alpha": float(material.roughness),
            "specular_reflectance": _rgb([2 * s for s in specular]),
        },
    }


def emitter_dict(light: Light) -> dict:
    if isinstance(light, PointLight):
        return {"type": "point", "position": list(light.position), "intensity": {"type": "rgb", "value": list(light.intensity)}}
    if isinstance(light, DirectionalLight):
        return {"type": "directional", "direction": list(light.direction),
                "irradiance": {"type": "rgb", "value": list(light.irradiance)}}
    raise TypeError(f"unknown light type {type(light).__name__}")


def sensor_dict(view: Camera, spp: int = 1, jitter: bool = False, seed: int = 0) -> dict:
    """Perspective sensor; box filter so each sample lands in its own pixel only."""
    width, height = view.resolution
    return {
        "type": "perspective",
        "fov_axis": "y",
        "fov": float(view.fov_deg),
        "to_world": mi.ScalarTransform4f().look_at(origin=list(view.position), target=list(view.target), up=list(view.up)),
        "sampler": {"type": "stratified", "sample_count": int(spp), "jitter": bool(jitter), "seed": int(seed)},
        "film": {"type": "hdrfilm", "width": int(width), "height": int(height), "rfilter": {"type": "box"},
                 "pixel_format": "rgb"},
    }


def content_key(scene: Scene) -> str:
    """Hash of everything that shapes the geometry and materials (not views, lights or names)."""
    core = replace(scene, views=(), lights=(), name="", description="", source="")
    return hashlib.sha256(repr(core).encode()).hexdigest()


def _mi_mesh(name: str, vertices: np.ndarray, faces: np.ndarray, bsdf, groove: np.ndarray,
             kind: np.ndarray) -> "mi.Mesh":
    used, local = np.unique(faces, return_inverse=True)
    props = mi.Properties()
    props["bsdf"] = bsdf
    # No vertex normals: the shading frame is the face's own, so grooves shade faceted.
    mesh = mi.Mesh(name, len(used), len(faces), props=props, has_vertex_normals=False, has_vertex_texcoords=False)
    params = mi.traverse(mesh)
    params["vertex_positions"] = mi.Float(vertices[used].astype(np.float32).ravel())
    params["faces"] = mi.UInt32(local.reshape(-1).astype(np.uint32))
    params.update()
    # Per-face provenance for the geometric AOVs; +1 so that 0 can never mean the slab by accident.
    mesh.add_attribute("face_groove", 1, mi.Float((groove + 1).astype(np.float32)))
    mesh.add_attribute("face_kind", 1, mi.Float(kind.astype(np.float32)))
    return mesh


def mitsuba_shapes(scene: Scene) -> tuple[GroovedMesh, list]:
    """The grooved mesh and one Mitsuba mesh per material, built once per scene content."""
    key = content_key(scene)
    if key not in _GEOMETRY_CACHE:
        mesh = grooved_mesh(scene)
        shapes = []
        for index, name in enumerate(mesh.material_names):
            bsdf = mi.load_dict(bsdf_dict(scene.materials[name]))
            mine = mesh.material == index
            shapes.append(_mi_mesh(f"{scene.name}.{name}", mesh.vertices, mesh.faces[mine], bsdf,
                                   mesh.groove[mine], mesh.kind[mine]))
        _GEOMETRY_CACHE[key] = (mesh, shapes)
    return _GEOMETRY_CACHE[key]


def mitsuba_scene(scene: Scene, view: Camera | None = None, light: Light | None = None, spp: int = 1,
                  jitter: bool = False, seed: int = 0, integrator: str = "direct") -> "mi.Scene":
    """A Mitsuba scene of the grooved mesh, with the light and sensor when given."""
    _, shapes = mitsuba_shapes(scene)
    desc: dict = {"type": "scene", "integrator": {"type": integrator}}
    for k, shape in enumerate(shapes):
        desc[f"shape_{k}"] = shape
    if light is not None:
        desc["light"] = emitter_dict(light)
    if view is not None:
        desc["sensor"] = sensor_dict(view, spp, jitter, seed)
    return mi.load_dict(desc)


def versions() -> dict[str, str]:
    return {"mitsuba_variant": mi.variant(), "mitsuba_version": mi.__version__, "drjit_version": dr.__version__}
