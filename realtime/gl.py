"""Headless OpenGL contexts (EGL: Mesa llvmpipe on a CPU, the vendor driver on a GPU)."""

from __future__ import annotations

import functools

import moderngl
from scenes.errors import GroovebenchError


class GLError(GroovebenchError, RuntimeError):
    pass


@functools.cache
def create_context() -> moderngl.Context:
    """The process's standalone OpenGL 3.3+ core context over EGL, with no window or display.

    One per process, shared by every technique: GL calls go to whichever context is current, and
    moderngl's ``with ctx:`` switching returns empty strings from glGetString on Mesa's EGL, so a
    second context would silently take over the first one's calls."""
    try:
        return moderngl.create_standalone_context(backend="egl", require=330)
    except Exception as exc:  # moderngl raises plain Exception when EGL has no device
        raise GLError(
            f"no headless OpenGL context over EGL ({exc}); install Mesa's EGL and GL drivers "
            "(Debian: libegl1 libegl-mesa0 libgl1-mesa-dri) or run on a machine with a GPU driver"
        ) from exc


def check_errors(ctx: moderngl.Context, what: str) -> None:
    error = ctx.error
    if error != "GL_NO_ERROR":
        raise GLError(f"OpenGL error after {what}: {error}")


def renderer_string(ctx: moderngl.Context) -> str:
    return f"{ctx.info['GL_RENDERER']} | {ctx.info['GL_VERSION']}"


def is_software(ctx: moderngl.Context) -> bool:
    """True on software rasterisers, whose GPU timer queries are meaningless."""
    name = ctx.info["GL_RENDERER"].lower()
    return any(word in name for word in ("llvmpipe", "softpipe", "swrast", "lavapipe"))
