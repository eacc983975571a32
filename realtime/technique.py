"""What a real-time technique is, so the paper's shader is one technique among several.

A technique turns a scene into something it can draw (``prepare``) and then draws views of it
into ``scenes.frames.Frame`` objects, the type the reference fills too. Every technique is found
by name in one registry (``realtime.registry``: ``create(name, **params)``) and draws through one
shared GL harness (``realtime.harness``). docs/design.md says how to add one.
"""

from __future__ import annotations

import statistics
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from scenes.frames import Frame
from scenes.model import Camera, Light, Scene

#: The two ways frames are timed (docs/design.md, the technique interface): GPU timer queries on a real GPU, wall time around
#: ``glFinish`` on a software rasteriser, whose timer queries are meaningless.
TIMING_METHODS = ("gpu-timer-query", "wall-clock-finish")
#: What a timed frame writes: "deployed", the program as a renderer ships it (one 8-bit sRGB
#: colour target with a depth buffer, no AOVs: the default, what every FPS means unless it says
#: otherwise); "aov", the program the comparisons read back (three RGBA32F AOV targets,
#: ``realtime.harness.AOV_LAYOUT``), whose extra writes a deployed frame does not pay for.
FRAME_TIMINGS = ("deployed", "aov")


@dataclass(frozen=True)
class FrameTimes:
    """Frame times in milliseconds, median after warm-up. ``method``: one of ``TIMING_METHODS``;
    ``renderer``: the GL renderer string; ``width`` x ``height``: pixels drawn; ``frame_timing``:
    which program was timed, one of ``FRAME_TIMINGS``."""

    median_ms: float
    samples_ms: tuple[float, ...]
    method: str
    renderer: str
    width: int
    height: int
    frame_timing: str

    def __post_init__(self):
        if self.frame_timing not in FRAME_TIMINGS:
            raise ValueError(f"frame_timing must be one of {FRAME_TIMINGS}, got {self.frame_timing!r}")

    @staticmethod
    def from_samples(samples: list[float], method: str, renderer: str, width: int, height: int,
                     frame_timing: str) -> "FrameTimes":
        return FrameTimes(statistics.median(samples), tuple(samples), method, renderer, width, height, frame_timing)


@dataclass(frozen=True)
class TechniqueFacts:
    """What every technique reports about one prepared scene, the same fields for all of them.

    ``name``: the registered name; ``gl_renderer``: renderer and version strings of the context;
    ``memory_bytes``: GPU memory of the scene's data (textures, buffers the technique adds; the
    base surface's mesh, which every technique draws, is not counted); ``memory_rule``: how that
    number is counted, in words (a report prints it beside the number); ``timing_method``: how
    ``frame_times`` measures (one of ``TIMING_METHODS``); ``extras``: the technique's own facts
    (resolutions, limits it was built with).
    """

    name: str
    gl_renderer: str
    memory_bytes: int
    memory_rule: str
    timing_method: str
    extras: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.memory_bytes < 0:
            raise ValueError(f"memory_bytes must be >= 0, got {self.memory_bytes}")
        if self.timing_method not in TIMING_METHODS:
            raise ValueError(f"timing_method must be one of {TIMING_METHODS}, got {self.timing_method!r}")

    @property
    def memory_kb(self) -> float:
        return self.memory_bytes / 1024.0

    def as_dict(self) -> dict:
        """The flat ``facts`` dict the pipeline reads: the typed fields, ``memory_kb``, then the
        extras (an extra never overrides a typed field)."""
        typed = {"technique": self.name, "gl_renderer": self.gl_renderer, "memory_bytes": self.memory_bytes,
                 "memory_kb": self.memory_kb, "memory_rule": self.memory_rule,
                 "timing_method": self.timing_method}
        return {**self.extras, **typed}


class PreparedScene(ABC):
    """A scene made ready to draw: textures uploaded, programs compiled."""

    #: The typed facts (``TechniqueFacts``).
    technique_facts: TechniqueFacts

    @property
    def facts(self) -> dict:
        """``technique_facts`` as one flat dict (``TechniqueFacts.as_dict``): the form the
        comparison pipeline and the records read today."""
        return self.technique_facts.as_dict()

    @abstractmethod
    def render(self, view: Camera, light: Light, mode: str = "center", k: int = 1) -> Frame:
        """One frame. ``center``: one sample at each pixel centre, AOVs filled; ``area``: a
        regular ``k x k`` grid of samples per pixel, averaged (radiance only)."""

    @abstractmethod
    def render_deployed(self, view: Camera, light: Light) -> np.ndarray:
        """One frame as deployed (what ``frame_times`` times by default): the (H, W, 4) uint8
        bytes of the 8-bit sRGB colour target, row 0 at the top; RGB the sRGB encoding of the
        linear radiance ``render`` returns, a = 255 where the surface is seen."""

    @abstractmethod
    def frame_times(self, view: Camera, light: Light, warmup: int = 5, frames: int = 30,
                    frame_timing: str = "deployed") -> dict[str, FrameTimes]:
        """Frame times of this technique (key 'technique') and of the plain technique on the same
        surface at the same resolution (key 'plain', the denominator of the overhead ratio),
        measured in one run, of the program ``frame_timing`` names (``FRAME_TIMINGS``)."""


class Technique(ABC):
    """A real-time method, configured (its parameters are constructor arguments) but not yet
    bound to a scene. ``name``: the name it is registered under."""

    name: str
    #: Per word parameter, the words it takes (``realtime.registry.check_choices`` refuses others).
    choices: dict[str, tuple[str, ...]] = {}
    #: What the technique cannot represent by design, in words: why the scenes' absolute bounds
    #: (which state what the paper's method must achieve) do not judge it, and its records are
    #: reported with ``passed`` null and this as their ``verdict_note`` (``groovebench.judge.verdict``).
    #: None: it declares it can represent everything the bounds ask, and is judged by them. A
    #: technique that says nothing is a peer.
    not_represented: str | None = ("it declares nothing of what it cannot represent, so it is not taken to meet the "
                                   "paper's bounds")

    @abstractmethod
    def prepare(self, scene: Scene) -> PreparedScene:
        ...
