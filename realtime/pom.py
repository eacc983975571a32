"""Parallax occlusion mapping (Tatarchuk, "Dynamic parallax occlusion mapping with approximate
soft shadows", I3D 2006), on a height map baked from the exact height oracle.

Per fragment (shaders/pom.frag.glsl, shared parts in shaders/height_map.glsl), in the paper's
shader's groove space (the Jacobian ``[dP/du / tiles_u, dP/dv / tiles_v, k N]`` at the exact pixel
ray's base point): the eye ray enters the height band at its top, ``scene.h_max``, and is
marched down to its bottom, ``scene.h_min``, in ``n`` equal height steps, ``n`` growing with the
view angle from ``min_steps`` head-on to ``max_steps`` at grazing (``mix(max, min, cos)``); the
first step on or below the height map's surface and the step before bracket the hit, which
``refine_steps`` halvings refine (binary search; the midpoint of the last bracket, within
``band / n / 2^(refine_steps + 1)`` of the crossing in height when the bracket holds one). A
ray over a texel whose surface reaches the top is hit there. From the hit the light ray is
marched up to the top of the band the same way (steps by the light's angle), starting the
refinement's tolerance plus ``SHADOW_OFFSET`` above the hit: a sample below the surface shadows
it, hard (the shading contract: shadowed is black). Normal from the normal map (read as
``filter`` says: ``realtime.bake.FILTERS``), material from the
material map (realtime/height_pass.py says why and what the maps hold), groove label -1.

What it gets wrong by design (measured, not special-cased): the maps' limits (height_pass.py),
features thinner than a linear step (the march steps over them), and no silhouettes (the base
surface is what is rasterised).

Memory: texels x bytes per texel of every map (``HeightMapPass.base_memory_bytes``).
"""

from __future__ import annotations

import moderngl

from realtime.bake import FILTERS, check_bake
from realtime.gl import create_context
from realtime.harness import Harness
from realtime.height_pass import NOT_REPRESENTED, HeightMapError, HeightMapPass, check_march, check_resolution
from realtime.registry import register
from realtime.technique import Technique, TechniqueFacts
from scenes.model import Scene


@register("pom")
class ParallaxOcclusionMapping(Technique):
    choices = {"filter": FILTERS}
    not_represented = NOT_REPRESENTED.format(name="parallax occlusion mapping")

    def __init__(self, ctx: moderngl.Context | None = None, resolution: int = 1024, min_steps: int = 8,
                 max_steps: int = 64, refine_steps: int = 10, edge_samples: int = 4, filter: str = "point"):
        """``resolution``: texels per tile side of every map (a power of two); ``min_steps`` /
        ``max_steps``: linear steps through the height band for a ray along the normal / at
        grazing (eye and light rays alike); ``refine_steps``: binary halvings of the eye ray's
        bracketed hit; ``edge_samples``: height samples per texel edge of the normal map's bake;
        ``filter``: how the normal map is read at the hit (``realtime.bake.FILTERS``)."""
        check_resolution("pom", resolution)
        check_march("pom", min_steps, max_steps, refine_steps, edge_samples)
        check_bake(HeightMapError, "pom", resolution, edge_samples)
        self.ctx = ctx or create_context()
        self.resolution, self.edge_samples = resolution, edge_samples
        self.min_steps, self.max_steps, self.refine_steps = min_steps, max_steps, refine_steps
        self.filter = filter

    def prepare(self, scene: Scene) -> "PreparedPom":
        return PreparedPom(Harness.for_context(self.ctx), scene, self)


class PreparedPom(HeightMapPass):
    def __init__(self, harness: Harness, scene: Scene, technique: ParallaxOcclusionMapping):
        super().__init__(harness, scene, technique.resolution, technique.edge_samples, technique.filter)
        self.finish("pom.frag.glsl", {"u_min_steps": technique.min_steps, "u_max_steps": technique.max_steps,
                                      "u_refine_steps": technique.refine_steps})
        side = technique.resolution
        self.technique_facts = TechniqueFacts(
            name=ParallaxOcclusionMapping.name, gl_renderer=harness.renderer, memory_bytes=self.base_memory_bytes(),
            memory_rule=self.base_memory_rule(), timing_method=harness.timing_method,
            extras={"resolution": (side, side), "mip_levels": len(self.levels), "texel_size": 1.0 / side,
                    "min_steps": technique.min_steps, "max_steps": technique.max_steps,
                    "refine_steps": technique.refine_steps, "edge_samples": technique.edge_samples,
                    "filter": technique.filter,
                    "filtered_normals": technique.filter == "trilinear", "bake_s": self.bake_s})
