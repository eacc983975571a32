"""Headless OpenGL contexts (EGL: Mesa llvmpipe on a CPU, the vendor driver on a GPU)."""

from __future__ import annotations

import functools

import moderngl
from scenes.errors import GroovebenchError


class GLError(GroovebenchError, RuntimeError):
    pass


#: The OpenGL version compute shaders need (``grooves:pass=compute``).
COMPUTE_VERSION = 430


@functools.cache
def create_context() -> moderngl.Context:
    """The process's standalone OpenGL core context over EGL, with no window or display: 4.3
    where the driver offers it (compute shaders), else 3.3, which every fragment program needs.

    One per process, shared by every technique: GL calls go to whichever context is current, and
    moderngl's ``with ctx:`` switching returns empty strings from glGetString on Mesa's EGL, so a
    second context would silently take over the first one's calls. Hence 4.3 is asked for first:
    NVIDIA's driver gives exactly the version asked for (3.3.0 for 3.3, reports/gpu), Mesa its
    highest (4.5 on llvmpipe either way). The fragment programs are ``#version 330`` in both."""
    failure = None
    for version in (COMPUTE_VERSION, 330):
        try:
            return moderngl.create_standalone_context(backend="egl", require=version)
        except Exception as exc:  # moderngl raises plain Exception when EGL has no device or version
            failure = exc
    raise GLError(
        f"no headless OpenGL 3.3 context over EGL ({failure}); install Mesa's EGL and GL drivers "
        "(Debian: libegl1 libegl-mesa0 libgl1-mesa-dri) or run on a machine with a GPU driver"
    ) from failure


def compute_unavailable(ctx: moderngl.Context) -> str | None:
    """Why ``ctx`` cannot run compute shaders, in words, or None where it can."""
    if ctx.version_code >= COMPUTE_VERSION:
        return None
    return (f"compute shaders need OpenGL {_dotted(COMPUTE_VERSION)}; this context is OpenGL "
            f"{_dotted(ctx.version_code)} ({ctx.info['GL_RENDERER']})")


def _dotted(version_code: int) -> str:
    """moderngl's version code as OpenGL writes it: 430 -> '4.3'."""
    return f"{version_code // 100}.{version_code // 10 % 10}"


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


_GL_PROGRAM_BINARY_LENGTH = 0x8741
_GL_NUM_PROGRAM_BINARY_FORMATS = 0x87FE


@functools.cache
def _gl_library():
    """The GL entry points of the process (GLVND's libOpenGL, else libGL), or None: the calls
    moderngl does not wrap go to whichever context is current, as moderngl's own do."""
    import ctypes

    for name in ("libOpenGL.so.0", "libGL.so.1"):
        try:
            lib = ctypes.CDLL(name)
            lib.glGetProgramBinary
        except (OSError, AttributeError):
            continue
        lib.glGetIntegerv.argtypes = [ctypes.c_uint, ctypes.POINTER(ctypes.c_int)]
        lib.glGetProgramiv.argtypes = [ctypes.c_uint, ctypes.c_uint, ctypes.POINTER(ctypes.c_int)]
        lib.glGetProgramBinary.argtypes = [ctypes.c_uint, ctypes.c_int, ctypes.POINTER(ctypes.c_int),
                                           ctypes.POINTER(ctypes.c_uint), ctypes.c_void_p]
        return lib
    return None


def program_binary(ctx: moderngl.Context, program: moderngl.Program) -> bytes | None:
    """The driver's binary of a linked ``program`` (glGetProgramBinary), or None where the driver
    offers no binary format. Its size measures the code the driver made of the program: a
    candidate shader's code size beside its time (groovebench/studies/shader_ab.py). What a
    binary holds is the driver's: Mesa's is its serialised intermediate form (NIR), not the machine
    code llvmpipe runs."""
    import ctypes

    lib = _gl_library()
    if lib is None:
        return None
    check_errors(ctx, "before reading a program's binary")  # earlier errors are their callers'
    formats, length = ctypes.c_int(0), ctypes.c_int(0)
    lib.glGetIntegerv(_GL_NUM_PROGRAM_BINARY_FORMATS, ctypes.byref(formats))
    lib.glGetProgramiv(program.glo, _GL_PROGRAM_BINARY_LENGTH, ctypes.byref(length))
    # A 3.3 driver without ARB_get_program_binary refuses both queries (GL_INVALID_ENUM), and one
    # may refuse to hand a program back (GL_INVALID_OPERATION): no binary, not a failed run.
    # Reading the error clears it, so later checks see only their own.
    if ctx.error != "GL_NO_ERROR" or formats.value == 0 or length.value <= 0:
        return None
    buffer = ctypes.create_string_buffer(length.value)
    written, binary_format = ctypes.c_int(0), ctypes.c_uint(0)
    lib.glGetProgramBinary(program.glo, length.value, ctypes.byref(written), ctypes.byref(binary_format), buffer)
    if ctx.error != "GL_NO_ERROR" or written.value <= 0:
        return None
    return buffer.raw[:written.value]


def program_binary_size(ctx: moderngl.Context, program: moderngl.Program) -> int | None:
    """Bytes of ``program_binary``, None where there is none."""
    binary = program_binary(ctx, program)
    return None if binary is None else len(binary)
