"""The registry of real-time techniques, by name (pbrt-v4's ``Create(name, params)`` style).

Each technique lives in one module and registers its class once::

    @register("normal_map")
    class NormalMap(Technique): ...

``create("normal_map", resolution=512)`` then builds it with those parameters. The built-in
techniques are listed in ``realtime.techniques``, which imports their modules; ``create`` and
``known`` import it first, so a caller never sees a half-filled registry.
"""

from __future__ import annotations

import importlib
import inspect

import moderngl

from realtime.technique import Technique
from scenes.errors import GroovebenchError

#: name -> technique class. Filled by ``register``; read it through ``known()``.
TECHNIQUES: dict[str, type[Technique]] = {}


class UnknownTechniqueError(GroovebenchError, ValueError):
    """A technique name that nothing registered, or parameters its class does not take."""


def register(name: str):
    """Class decorator: file the technique class under ``name`` (and set its ``name``)."""
    def decorate(cls: type[Technique]) -> type[Technique]:
        if name in TECHNIQUES and TECHNIQUES[name] is not cls:
            raise GroovebenchError(f"technique '{name}' is registered twice ({TECHNIQUES[name].__qualname__}, "
                                   f"{cls.__qualname__})")
        cls.name = name
        TECHNIQUES[name] = cls
        return cls
    return decorate


def _load_builtins() -> None:
    importlib.import_module("realtime.techniques")


def known() -> list[str]:
    """The registered names, sorted."""
    _load_builtins()
    return sorted(TECHNIQUES)


def create(name: str, ctx: moderngl.Context | None = None, **params) -> Technique:
    """The technique registered as ``name``, built with ``params`` (its constructor's keyword
    arguments) on ``ctx`` (default: the process's one context, ``realtime.gl.create_context``)."""
    _load_builtins()
    if name not in TECHNIQUES:
        raise UnknownTechniqueError(f"technique: unknown name '{name}'; known: {', '.join(sorted(TECHNIQUES))}")
    cls = TECHNIQUES[name]
    accepted = [p for p in inspect.signature(cls.__init__).parameters if p not in ("self", "ctx")]
    unknown = sorted(set(params) - set(accepted))
    if unknown:
        raise UnknownTechniqueError(f"technique '{name}': unknown parameter(s) {', '.join(unknown)}; "
                                    f"it takes: {', '.join(accepted) or 'none'}")
    return cls(ctx, **params)


def parse_names(text: str) -> list[str]:
    """``'grooves,normal_map'`` -> ``['grooves', 'normal_map']``, each checked against the
    registry (for a ``--technique NAME[,NAME...]`` option)."""
    names = [part.strip() for part in text.split(",") if part.strip()]
    if not names:
        raise UnknownTechniqueError(f"technique: no name given; known: {', '.join(known())}")
    for name in names:
        if name not in known():
            raise UnknownTechniqueError(f"technique: unknown name '{name}'; known: {', '.join(known())}")
    return names
