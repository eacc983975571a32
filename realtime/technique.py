"""What a real-time technique is, so the paper's shader is one technique among several.

A technique turns a scene into something it can draw (``prepare``) and then draws views of it
into ``scenes.frames.Frame`` objects, the type the reference fills too. Normal mapping, parallax
occlusion mapping or rasterising the true mesh plug in by implementing these two classes and
registering in ``TECHNIQUES``.
"""

from __future__ import annotations

import statistics
from abc import ABC, abstractmethod
from dataclasses import dataclass

from scenes.frames import Frame
from scenes.model import Camera, Light, Scene


@dataclass(frozen=True)
class FrameTimes:
    """Frame times in milliseconds, median after warm-up. ``method``: 'gpu-timer-query' or
    'wall-clock-finish' (software rasterisers); ``renderer``: the GL renderer string."""

    median_ms: float
    samples_ms: tuple[float, ...]
    method: str
    renderer: str
    width: int
    height: int

    @staticmethod
    def from_samples(samples: list[float], method: str, renderer: str, width: int, height: int) -> "FrameTimes":
        return FrameTimes(statistics.median(samples), tuple(samples), method, renderer, width, height)


class PreparedScene(ABC):
    """A scene made ready to draw: textures uploaded, programs compiled."""

    #: Facts for the report: texture resolutions, memory, limits the program was built with.
    facts: dict

    @abstractmethod
    def render(self, view: Camera, light: Light, mode: str = "center", k: int = 1) -> Frame:
        """One frame. ``center``: one sample at each pixel centre, AOVs filled; ``area``: a
        regular ``k x k`` grid of samples per pixel, averaged (radiance only)."""

    @abstractmethod
    def frame_times(self, view: Camera, light: Light, warmup: int = 5, frames: int = 30) -> dict[str, FrameTimes]:
        """Frame times of this technique (key 'technique') and of a plain shader of the same
        surface at the same resolution (key 'plain'), measured in one run."""


class Technique(ABC):
    name: str

    @abstractmethod
    def prepare(self, scene: Scene) -> PreparedScene:
        ...
