"""The paper's technique: grooves evaluated per fragment from the grid and data textures."""

from __future__ import annotations

import math
import time

import moderngl
import numpy as np

from realtime.gl import check_errors, create_context, is_software, renderer_string
from realtime.packing import PackedScene, pack_scene
from realtime.shaders import load_source
from realtime.technique import FrameTimes, PreparedScene, Technique
from scenes.camera import camera_frame
from scenes.frames import Frame
from scenes.geometry import SHADOW_OFFSET
from scenes.model import Camera, Light, PointLight, Scene

#: Tolerance in groove units (texture units, so independent of the scene's world size) for ties
#: between candidate surfaces: texture coordinates in [0, 1] carry float32 rounding of about
#: 6e-8, so coincident surfaces reached through different constraints differ by about that.
EPSILON = 2e-8


NEAR, FAR = 1e-3, 1e3


def view_projection(cam: Camera) -> np.ndarray:
    """OpenGL clip-from-world matrix (column vectors) for the convention of ``scenes.camera``."""
    forward, right, up = camera_frame(cam)
    eye = np.asarray(cam.position, dtype=np.float64)
    view = np.eye(4)
    view[0, :3], view[1, :3], view[2, :3] = right, up, -forward
    view[:3, 3] = -view[:3, :3] @ eye
    width, height = cam.resolution
    f = 1.0 / math.tan(math.radians(cam.fov_deg) / 2)
    proj = np.zeros((4, 4))
    proj[0, 0] = f * height / width
    proj[1, 1] = f
    proj[2, 2] = (FAR + NEAR) / (NEAR - FAR)
    proj[2, 3] = 2 * FAR * NEAR / (NEAR - FAR)
    proj[3, 2] = -1.0
    return proj @ view


def camera_uniforms(cam: Camera, width: int, height: int) -> dict[str, tuple]:
    """The shader's exact pixel rays (``scenes.camera.pixel_rays``) for a ``width`` x ``height``
    framebuffer: ``u_cam_right`` and ``u_cam_up`` scaled to the image plane's half-extents."""
    forward, right, up = camera_frame(cam)
    tan_half = math.tan(math.radians(cam.fov_deg) / 2)
    return {"u_cam_forward": tuple(forward), "u_cam_right": tuple(right * tan_half * width / height),
            "u_cam_up": tuple(up * tan_half), "u_viewport": (float(width), float(height))}


def surface_vertices(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """Interleaved vertex data of the base surface (position, uv, dP/du, dP/dv, normal) and the
    triangle indices, from the surface's own tessellation."""
    mesh = scene.surface.tessellate()
    rows = np.concatenate([mesh["position"], mesh["uv"], mesh["dpdu"], mesh["dpdv"], mesh["normal"]], axis=-1)
    return rows.astype(np.float32), mesh["triangles"].astype(np.uint32)


class GrooveShader(Technique):
    """Bosch & Patow's shader; one GL context serves every scene prepared with it."""

    name = "groove_shader"

    def __init__(self, ctx: moderngl.Context | None = None, extra_defines: dict[str, object] | None = None):
        """``extra_defines``: more ``#define NAME VALUE`` lines for the fragment programs, e.g.
        ``{"PROFILE_OFFSET": 1e-4}`` to perturb the shader on purpose (tests/test_regression.py)."""
        self.ctx = ctx or create_context()
        self.extra_defines = dict(extra_defines or {})

    def prepare(self, scene: Scene) -> "PreparedGrooves":
        return PreparedGrooves(self.ctx, scene, self.extra_defines)


class PreparedGrooves(PreparedScene):
    def __init__(self, ctx: moderngl.Context, scene: Scene, extra_defines: dict[str, object] | None = None):
        self.ctx, self.scene = ctx, scene
        self._framebuffers: dict[tuple[int, int], moderngl.Framebuffer] = {}
        start = time.perf_counter()
        self.packed: PackedScene = pack_scene(scene)
        pack_s = time.perf_counter() - start
        defines = {
            "MAX_CELL_ELEMENTS": max(1, self.packed.max_cell_elements),
            "MAX_PROFILE_POINTS": max(2, self.packed.max_profile_points),
            **(extra_defines or {}),
        }
        self.programs = {
            "technique": self._program(defines),
            "plain": self._program({**defines, "NO_GROOVES": 1}),
        }
        grid = self.packed.grid
        self.grid_texture = ctx.texture((grid.shape[1], grid.shape[0]), 1, grid.tobytes(), dtype="u4")
        data = self.packed.data
        self.data_texture = ctx.texture((data.shape[1], data.shape[0]), 4, data.tobytes(), dtype="f4")
        for texture in (self.grid_texture, self.data_texture):
            texture.filter = (moderngl.NEAREST, moderngl.NEAREST)
        vertices, triangles = surface_vertices(scene)
        self.vbo = ctx.buffer(vertices.tobytes())
        self.ibo = ctx.buffer(triangles.tobytes())
        self.vaos = {
            # skip_errors: the plain program has no use for the texture coordinates
            key: ctx.vertex_array(prog, [(self.vbo, "3f 2f 3f 3f 3f", "in_position", "in_uv", "in_dpdu", "in_dpdv", "in_normal")],
                                  index_buffer=self.ibo, index_element_size=4, skip_errors=True)
            for key, prog in self.programs.items()
        }
        check_errors(ctx, f"preparing scene '{scene.name}'")
        self.facts = {
            "grid_res": self.packed.grid_res,
            "data_res": self.packed.data_res,
            "memory_kb": self.packed.memory_kb,
            "texels_used": self.packed.texels_used,
            "cell_entries": int(self.packed.cell_counts.sum()),
            "max_cell_elements": self.packed.max_cell_elements,
            "reach": self.packed.reach,
            "pack_s": pack_s,
            "gl_renderer": renderer_string(ctx),
        }

    def _program(self, defines: dict) -> moderngl.Program:
        return self.ctx.program(
            vertex_shader=load_source("surface.vert.glsl"),
            fragment_shader=load_source("grooves.frag.glsl", defines),
        )

    def _set_uniforms(self, prog: moderngl.Program, view: Camera, width: int, height: int, light: Light) -> None:
        from dataclasses import replace

        values = {
            "u_view_proj": view_projection(replace(view, resolution=(width, height))).T.astype("f4").tobytes(),
            "u_eye": tuple(view.position),
            "u_height_scale": self.scene.surface.height_scale,
            "u_grid_res": self.packed.grid_res,
            "u_tiles": tuple(self.scene.surface.tiles),
            "u_material_base": self.packed.material_base,
            "u_base_material": self.packed.material_index[self.scene.surface.material],
            "u_light_is_point": isinstance(light, PointLight),
            "u_light_position": tuple(light.position) if isinstance(light, PointLight) else (0.0, 0.0, 0.0),
            "u_light_direction": (0.0, 0.0, -1.0) if isinstance(light, PointLight) else tuple(light.direction),
            "u_light_power": tuple(light.intensity) if isinstance(light, PointLight) else tuple(light.irradiance),
            "u_eps": EPSILON,
            "u_shadow_offset": SHADOW_OFFSET,
            "u_height_band": self._height_band(),
            **camera_uniforms(view, width, height),
            "u_grid": 0,
            "u_data": 1,
        }
        for name, value in values.items():
            if name not in prog:
                continue  # the plain program has no grid uniforms
            if isinstance(value, bytes):
                prog[name].write(value)
            else:
                prog[name].value = value

    def _height_band(self) -> tuple[float, float]:
        lo, hi = self.scene.h_min, self.scene.h_max
        # wider than float32 rounding and than the light ray's start offset, never reaching a feature
        margin = 0.01 * (hi - lo) + 2 * SHADOW_OFFSET
        return (lo - margin, hi + margin)

    def _draw(self, key: str, view: Camera, light: Light, width: int, height: int, fbo) -> None:
        prog = self.programs[key]
        self._set_uniforms(prog, view, width, height, light)
        self.grid_texture.use(0)
        self.data_texture.use(1)
        fbo.use()
        self.ctx.viewport = (0, 0, width, height)
        fbo.clear(0.0, 0.0, 0.0, 0.0)
        self.ctx.enable(moderngl.CULL_FACE)
        self.vaos[key].render(moderngl.TRIANGLES)

    def _framebuffer(self, width: int, height: int) -> moderngl.Framebuffer:
        # Kept per size: releasing the bound framebuffer makes the next one's creation fail
        # with GL_INVALID_OPERATION in moderngl, and re-creating per frame would be timed too.
        if (width, height) not in self._framebuffers:
            attachments = [self.ctx.texture((width, height), 4, dtype="f4") for _ in range(3)]
            self._framebuffers[(width, height)] = self.ctx.framebuffer(color_attachments=attachments)
        return self._framebuffers[(width, height)]

    def render(self, view: Camera, light: Light, mode: str = "center", k: int = 1,
               program: str = "technique") -> Frame:
        """As ``PreparedScene.render``; ``program='plain'`` draws the plain shader of the same
        surface instead (the overhead ratio's baseline)."""
        if mode not in ("center", "area"):
            raise ValueError(f"mode must be 'center' or 'area', got {mode!r}")
        k = 1 if mode == "center" else k
        width, height = view.resolution
        fbo = self._framebuffer(width * k, height * k)
        start = time.perf_counter()
        self._draw(program, view, light, width * k, height * k, fbo)
        images = [np.frombuffer(fbo.read(attachment=i, components=4, dtype="f4"), dtype=np.float32)
                  .reshape(height * k, width * k, 4)[::-1] for i in range(3)]
        render_s = time.perf_counter() - start
        check_errors(self.ctx, f"rendering '{self.scene.name}' view '{view.name}'")
        info = {"gl_renderer": self.facts["gl_renderer"], "technique": GrooveShader.name}
        timings = {"render_s": render_s}
        if mode == "area":
            radiance = images[0][..., :3].reshape(height, k, width, k, 3).mean(axis=(1, 3))
            return Frame(radiance=radiance.astype(np.float32), samples=k * k, timings=timings, info=info)
        radiance, normal, position = images
        hit = radiance[..., 3] > 0.5
        return Frame(
            radiance=np.ascontiguousarray(radiance[..., :3]),
            samples=1,
            hit=hit,
            position=np.where(hit[..., None], position[..., :3], np.nan).astype(np.float32),
            normal=np.ascontiguousarray(normal[..., :3]),
            lit=hit & (normal[..., 3] > 0.5),
            groove=np.where(hit, np.rint(position[..., 3]).astype(np.int32) - 1, -1),
            timings=timings,
            info=info,
        )

    def frame_times(self, view: Camera, light: Light, warmup: int = 5, frames: int = 30) -> dict[str, FrameTimes]:
        width, height = view.resolution
        fbo = self._framebuffer(width, height)
        software = is_software(self.ctx)
        results = {}
        for key in ("plain", "technique"):
            samples = []
            for i in range(warmup + frames):
                if software:
                    self.ctx.finish()
                    start = time.perf_counter()
                    self._draw(key, view, light, width, height, fbo)
                    self.ctx.finish()
                    elapsed_ms = (time.perf_counter() - start) * 1e3
                else:
                    query = self.ctx.query(time=True)
                    with query:
                        self._draw(key, view, light, width, height, fbo)
                    elapsed_ms = query.elapsed / 1e6
                if i >= warmup:
                    samples.append(elapsed_ms)
            results[key] = FrameTimes.from_samples(
                samples, "wall-clock-finish" if software else "gpu-timer-query",
                self.facts["gl_renderer"], width, height)
        check_errors(self.ctx, f"timing '{self.scene.name}'")
        return results
