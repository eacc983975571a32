"""The machinery every curved surface shares (``scenes.surfaces``' sphere and cylinder,
``scenes.mesh_surface``'s triangle mesh): groove space <-> surface uv, the Jacobian, and the
tessellated base mesh. Its own module so that the surface modules import it and not each other.
"""

from __future__ import annotations

import numpy as np


class Parametric:
    """Shared machinery: groove space <-> surface uv, and the tessellated base mesh."""

    tiles: tuple[int, int]
    height_scale: float
    #: Whether u (v) meets itself: u = 1 is u = 0 on a sphere or a cylinder.
    wraps: tuple[bool, bool] = (True, False)
    #: Whether ``to_world`` is affine on each piece of the reference's flat mesh (a plane, a flat
    #: triangle mesh): then warped flat faces stay flat and their own normals are exact.
    piecewise_affine: bool = False

    def frame(self, uv):  # pragma: no cover - each surface defines it
        raise NotImplementedError

    def to_world(self, xyh) -> np.ndarray:
        """Groove-space points ``(..., 3)`` (tile coordinates and height) to world points."""
        xyh = np.asarray(xyh, dtype=np.float64)
        uv = xyh[..., :2] / np.asarray(self.tiles, dtype=np.float64)
        p, _, _, n = self.frame(uv)
        return p + (self.height_scale * xyh[..., 2:3]) * n

    def jacobian_at(self, uv) -> np.ndarray:
        """(..., 3, 3): columns d/dx, d/dy of P in groove space and k N, at surface coordinates ``uv``."""
        _, du, dv, n = self.frame(uv)
        return np.stack([du / self.tiles[0], dv / self.tiles[1], self.height_scale * n], axis=-1)

    def tessellate(self, detail: tuple[int, int]):
        """The base surface as triangles for the rasteriser: per vertex ``position, uv, dP/du,
        dP/dv, N`` (arrays (V, ...)) and ``triangles`` (T, 3)."""
        nu, nv = detail
        u, v = np.meshgrid(np.linspace(0, 1, nu + 1), np.linspace(0, 1, nv + 1))
        uv = np.stack([u.ravel(), v.ravel()], axis=-1)
        p, du, dv, n = self.frame(uv)
        idx = np.arange((nu + 1) * (nv + 1)).reshape(nv + 1, nu + 1)
        a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]
        triangles = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
        return {"position": p, "uv": uv, "dpdu": du, "dpdv": dv, "normal": n, "triangles": triangles}
