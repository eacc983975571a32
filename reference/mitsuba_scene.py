"""The scene model as a Mitsuba 3 scene: one mesh per material (face normals on a plane, exact
shading normals on a curved surface), the shading contract's BSDF, delta lights and a pinhole
sensor at the project's pixel convention.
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
from reference.normals import shading_mesh  # noqa: E402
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
             kind: np.ndarray, normals: np.ndarray | None = None,
             groove_vertices: np.ndarray | None = None, face_ids: np.ndarray | None = None) -> "mi.Mesh":
    """One Mitsuba mesh of ``faces`` (indices into ``vertices``). Without ``normals`` it has no
    vertex normals: the shading frame is the face's own, so grooves shade faceted (exact on a
    plane). With ``normals`` (per vertex, as ``reference.normals.shading_mesh`` makes them: split
    at creases) the shading frame is the interpolated exact normal of the curved surface.
    ``groove_vertices``: per vertex groove-space ``(x, y, h)``, kept as the vertex attribute
    ``vertex_xyh`` (interpolated at a hit: the point of the flat solid the hit stands for).
    ``face_ids``: per face its index in the ``GroovedMesh`` (face attribute ``face_id``), for
    ``reference.exact``."""
    used, local = np.unique(faces, return_inverse=True)
    props = mi.Properties()
    props["bsdf"] = bsdf
    mesh = mi.Mesh(name, len(used), len(faces), props=props, has_vertex_normals=normals is not None,
                   has_vertex_texcoords=False)
    params = mi.traverse(mesh)
    params["vertex_positions"] = mi.Float(vertices[used].astype(np.float32).ravel())
    params["faces"] = mi.UInt32(local.reshape(-1).astype(np.uint32))
    if normals is not None:
        params["vertex_normals"] = mi.Float(normals[used].astype(np.float32).ravel())
    params.update()
    # Per-face provenance for the geometric AOVs; +1 so that 0 can never mean the slab by accident.
    mesh.add_attribute("face_groove", 1, mi.Float((groove + 1).astype(np.float32)))
    mesh.add_attribute("face_kind", 1, mi.Float(kind.astype(np.float32)))
    if groove_vertices is not None:
        mesh.add_attribute("vertex_xyh", 3, mi.Float(groove_vertices[used].astype(np.float32).ravel()))
        # The face's groove-space edges: the flat face whose warp is the true surface there.
        tri = groove_vertices[faces]
        for k, edge in ((1, "face_e1"), (2, "face_e2")):
            mesh.add_attribute(edge, 3, mi.Float((tri[:, k] - tri[:, 0]).astype(np.float32).ravel()))
    if face_ids is not None:
        if len(face_ids) and face_ids.max() >= 2**24:
            raise ValueError("face ids past 2^24 do not survive a float32 attribute")
        mesh.add_attribute("face_id", 1, mi.Float(face_ids.astype(np.float32)))
    return mesh


def shapes_from_mesh(scene: Scene, mesh: GroovedMesh) -> list:
    """One Mitsuba mesh per material of ``mesh``. On a curved surface each carries exact shading
    normals (``reference.normals``): its faces are chords whose own normals are off by half a
    chord's angle; on a plane (or a mesh with one normal per triangle) the face normals are exact
    and are kept."""
    shapes = []
    curved = not scene.surface.piecewise_affine  # neither a plane nor a mesh of one normal per triangle
    for index, name in enumerate(mesh.material_names):
        bsdf = mi.load_dict(bsdf_dict(scene.materials[name]))
        mine = mesh.material == index
        if curved:
            vertex_of, faces, normals = shading_mesh(scene.surface, mesh.vertices, mesh.groove_vertices,
                                                     mesh.faces[mine])
            shapes.append(_mi_mesh(f"{scene.name}.{name}", mesh.vertices[vertex_of], faces, bsdf,
                                   mesh.groove[mine], mesh.kind[mine], normals, mesh.groove_vertices[vertex_of],
                                   np.flatnonzero(mine)))
        else:
            shapes.append(_mi_mesh(f"{scene.name}.{name}", mesh.vertices, mesh.faces[mine], bsdf,
                                   mesh.groove[mine], mesh.kind[mine]))
    return shapes


def mitsuba_shapes(scene: Scene, refine: float | None = None) -> tuple[GroovedMesh, list]:
    """The grooved mesh and one Mitsuba mesh per material, built once per scene content (and
    refine length, when not the default)."""
    key = content_key(scene) if refine is None else (content_key(scene), float(refine))
    if key not in _GEOMETRY_CACHE:
        mesh = grooved_mesh(scene, refine=refine)
        _GEOMETRY_CACHE[key] = (mesh, shapes_from_mesh(scene, mesh))
    return _GEOMETRY_CACHE[key]


_EXACT_CACHE: dict = {}


def exact_visibility(scene: Scene, refine: float | None = None):
    """``reference.exact.ExactVisibility`` of the scene's mesh (curved surfaces), built once."""
    from reference.exact import ExactVisibility

    key = content_key(scene) if refine is None else (content_key(scene), float(refine))
    if key not in _EXACT_CACHE:
        mesh, _ = mitsuba_shapes(scene, refine)
        _EXACT_CACHE[key] = ExactVisibility(scene.surface, mesh)
    return _EXACT_CACHE[key]


def mitsuba_scene(scene: Scene, view: Camera | None = None, light: Light | None = None, spp: int = 1,
                  jitter: bool = False, seed: int = 0, integrator: str = "direct",
                  refine: float | None = None) -> "mi.Scene":
    """A Mitsuba scene of the grooved mesh, with the light and sensor when given. ``refine``: a
    refine length other than ``reference.csg.refine_length(scene)`` (convergence studies; the
    mesh is cached per refine length too)."""
    _, shapes = mitsuba_shapes(scene, refine)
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
