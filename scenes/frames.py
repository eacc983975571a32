"""What every renderer returns: one frame of radiance plus the per-pixel geometric AOVs.

Both sides (the reference and every real-time technique) fill the same type, so metrics and
reports never need to know which renderer made an image.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Frame:
    """One rendered view under one light. Arrays are row-major, row 0 at the top of the image.

    ``radiance``: (H, W, 3) float32 linear RGB (W sr^-1 m^-2). In *center* mode the geometric
    AOVs are filled: ``hit`` (H, W) bool, the pixel's ray met the surface; ``position`` (H, W, 3)
    world hit point (NaN where no hit); ``normal`` (H, W, 3) unit world normal of the visible facet
    (0 where no hit); ``lit`` (H, W) bool, the visible point sees the light; ``groove`` (H, W)
    int32, index in ``scene.grooves`` of the groove whose face is seen, -1 for the base surface
    (and where nothing is hit). In *area* mode they
    are ``None``. ``samples``: samples per pixel. ``timings``: seconds or milliseconds, keys say
    which (``frame_ms``, ``render_s``, ``build_s``). ``info``: renderer facts (GL renderer string,
    Mitsuba variant, versions).
    """

    radiance: np.ndarray
    samples: int
    hit: np.ndarray | None = None
    position: np.ndarray | None = None
    normal: np.ndarray | None = None
    lit: np.ndarray | None = None
    groove: np.ndarray | None = None
    timings: dict[str, float] = field(default_factory=dict)
    info: dict[str, str] = field(default_factory=dict)

    @property
    def has_aovs(self) -> bool:
        return self.normal is not None
