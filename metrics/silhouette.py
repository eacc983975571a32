"""The silhouette band: pixels where the true geometry can change the outline and a technique
that shades the base surface only cannot (reported apart from the interior: docs/accuracy.md)."""

from __future__ import annotations

import numpy as np



def _bool_image(a, name: str) -> np.ndarray:
    a = np.asarray(a)
    if a.dtype != np.bool_ or a.ndim != 2:
        raise ValueError(f"{name}: expected an (H, W) bool array, got {a.dtype} of shape {a.shape}")
    return a


def outline(hit: np.ndarray) -> np.ndarray:
    """(H, W) bool: pixels of ``hit`` or not, with a 4-neighbour of the other kind."""
    hit = _bool_image(hit, "hit")
    padded = np.pad(hit, 1, mode="edge")
    differs = np.zeros_like(hit)
    for dy, dx in ((0, 1), (2, 1), (1, 0), (1, 2)):
        differs |= padded[dy:dy + hit.shape[0], dx:dx + hit.shape[1]] != hit
    return differs


def silhouette_band(base_hit: np.ndarray, view_deg: np.ndarray, max_angle_deg: float,
                    true_hit: np.ndarray) -> np.ndarray:
    """(H, W) bool. A pixel is in the band when its base point is seen beyond ``max_angle_deg``
    from the normal (the method's validity, grid.max_angle_deg), when the true geometry's coverage
    ``true_hit`` differs from the base surface's ``base_hit`` there (a groove cut into the outline),
    or when it borders the base outline (its one sample decides between surface and background)."""
    base_hit = _bool_image(base_hit, "base_hit")
    true_hit = _bool_image(true_hit, "true_hit")
    view_deg = np.asarray(view_deg, dtype=np.float64)
    if view_deg.shape != base_hit.shape or true_hit.shape != base_hit.shape:
        raise ValueError(f"shapes differ: base_hit {base_hit.shape}, view_deg {view_deg.shape}, true_hit {true_hit.shape}")
    grazing = base_hit & ~(view_deg <= max_angle_deg)  # NaN angles (no base point) count as grazing
    return grazing | (true_hit != base_hit) | outline(base_hit)
