"""Loading the ``.glsl`` files beside this module, with ``#include "file"`` and defines."""

from __future__ import annotations

import importlib.resources
import re
from contextlib import contextmanager
from pathlib import Path
from scenes.errors import GroovebenchError

#: ``realtime``'s package data (pyproject.toml), installed or in a checkout; a real folder, since
#: pip installs a wheel unzipped. The renderers do not import the pipeline, so this module, not
#: ``groovebench.data_files``, owns where the shaders are.
SHADER_DIR = Path(importlib.resources.files(__package__)) / "shaders"
_INCLUDE = re.compile(r'^\s*#include\s+"([^"]+)"\s*$', re.MULTILINE)


class ShaderSourceError(GroovebenchError, RuntimeError):
    pass


@contextmanager
def sources_from(folder: Path):
    """Programs loaded inside read their ``.glsl`` files from ``folder`` instead of
    ``shaders/`` (groovebench/studies/shader_ab.py: other revisions' shaders over this tree's
    packing). Compilation happens when a technique is prepared, so prepare inside. One thread."""
    global SHADER_DIR
    before = SHADER_DIR
    SHADER_DIR = Path(folder)
    try:
        yield
    finally:
        SHADER_DIR = before


def load_source(name: str, defines: dict[str, object] | None = None) -> str:
    """The source of ``shaders/NAME`` with includes expanded and ``defines`` after ``#version``."""
    return program_source(_expand(name, ()), defines, str(SHADER_DIR / name))


def program_source(text: str, defines: dict[str, object] | None = None, where: str = "program text") -> str:
    """A program given as ``text``, its ``#include "file"`` lines expanded from ``shaders/`` and
    ``defines`` placed after its ``#version`` line; ``where`` names it in errors."""
    source = _INCLUDE.sub(lambda m: _expand(m.group(1), (where,)), text)
    lines = source.splitlines()
    if not lines or not lines[0].startswith("#version"):
        raise ShaderSourceError(f"{where}: must start with #version")
    block = [f"#define {key} {value}" for key, value in (defines or {}).items()]
    return "\n".join([lines[0], *block, f"#line 2", *lines[1:]]) + "\n"


def _expand(name: str, stack: tuple[str, ...]) -> str:
    if name in stack:
        raise ShaderSourceError(f"#include cycle: {' -> '.join(stack + (name,))}")
    path = SHADER_DIR / name
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ShaderSourceError(f"{path}: no such shader file (included from {stack[-1] if stack else 'the program'})") from None
    return _INCLUDE.sub(lambda m: _expand(m.group(1), stack + (name,)), text)
