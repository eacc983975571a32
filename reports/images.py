"""PNG output (Pillow), atomic."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ._atomic import atomic_path


def write_png(path, rgb_uint8) -> Path:
    """Write an (H, W, 3) (also (H, W) grey or (H, W, 4) RGBA) uint8 image to ``path`` atomically."""
    from PIL import Image

    a = np.asarray(rgb_uint8)
    if a.dtype != np.uint8:
        raise ValueError(f"rgb_uint8: expected dtype uint8, got {a.dtype}")
    if not (a.ndim == 2 or (a.ndim == 3 and a.shape[2] in (3, 4))) or 0 in a.shape[:2]:
        raise ValueError(f"rgb_uint8: expected shape (H, W, 3), (H, W, 4) or (H, W), got {a.shape}")
    img = Image.fromarray(np.ascontiguousarray(a))
    target = Path(path)
    with atomic_path(target, suffix=".png") as tmp:
        img.save(tmp, format="PNG")
    return target
