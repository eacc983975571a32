"""The surface interface (``Surface``) and the machinery every curved surface shares
(``scenes.surfaces``' sphere and cylinder, ``scenes.mesh_surface``'s triangle mesh): groove space
<-> surface uv, the Jacobian, and the tessellated base mesh. Its own module so that the surface
modules import it and not each other.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np


class Surface(Protocol):
    """What every surface (``scenes.model.Plane``, ``Sphere``, ``Cylinder``, ``MeshSurface``)
    offers, so that code asks the surface instead of switching on its ``kind`` (which names it in
    scene files and messages). Units: uv in [0, 1]^2, groove units (uv times the tiles) for
    margins, metres for positions and radii."""

    kind: str
    tiles: tuple[int, int]
    height_scale: float
    wraps: tuple[bool, bool]
    piecewise_affine: bool

    def frame(self, uv): ...
    def to_world(self, xyh) -> np.ndarray: ...
    def to_groove(self, xyz) -> np.ndarray: ...
    def intersect(self, origin, dirs): ...
    def tessellate(self, detail=...): ...
    def jacobian_at(self, uv) -> np.ndarray: ...

    def shader_jacobian(self, uv) -> np.ndarray:
        """(..., 3, 3): the linearisation ``[dP/dx, dP/dy, k N]`` the shader works in at ``uv``."""

    def covers_unit_square(self) -> bool:
        """Whether the surface is the whole of uv's [0, 1]^2 (else the reference crops its slab)."""

    @property
    def bend_radius(self) -> float:
        """Smallest radius of curvature of the base surface (metres; inf on a plane)."""

    def interior(self, uv, margin: float) -> np.ndarray:
        """(...,) bool: whether each point lies at least ``margin`` groove units inside the
        surface's edges (a wrapping direction has none)."""

    def holds_hull(self, uv, hull, clearance) -> np.ndarray:
        """(...,) bool: whether the convex groove-space hull (..., K, 2) around each base point
        ``uv`` stays ``clearance`` (...,) groove units inside the surface's edges."""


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

    def shader_jacobian(self, uv) -> np.ndarray:
        """The vertices the shader interpolates carry the exact frame, so the exact Jacobian (to
        the tessellation's interpolation error)."""
        return np.asarray(self.jacobian_at(uv), dtype=np.float64)

    def covers_unit_square(self) -> bool:
        return True

    def interior(self, uv, margin: float) -> np.ndarray:
        """Sphere and cylinder wrap in u: only v has edges (a sphere's poles, a cylinder's ends).
        ``margin`` in groove units: a tile of uv holds 1 / tiles of it."""
        per_axis = margin / np.asarray(self.tiles, dtype=np.float64)
        return (uv[..., 1] >= per_axis[1]) & (uv[..., 1] <= 1 - per_axis[1])

    def holds_hull(self, uv, hull, clearance) -> np.ndarray:
        return hull_inside_tiles(self, hull, clearance)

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


def hull_inside_tiles(surface, hull: np.ndarray, clearance: np.ndarray) -> np.ndarray:
    """A convex hull (..., K, 2) is inside the tiles' rectangle, ``clearance`` (...,) groove units
    from its edges, when all its corners are; only directions that do not wrap have edges."""
    tiles = np.asarray(surface.tiles, dtype=np.float64)
    c = clearance[..., None]
    lo = (hull >= c[..., None, :]).all(axis=-2)
    hi = (hull <= tiles - c[..., None, :]).all(axis=-2)
    return (lo & hi)[..., ~np.asarray(surface.wraps)].all(axis=-1)
