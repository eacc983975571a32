"""Curved parametric surfaces. Each maps surface coordinates ``(u, v)`` in [0, 1]^2 to a world
point ``P(u, v)`` with unit normal ``N(u, v)`` and a height scale ``k``; the true grooved surface
is ``P + k H N`` (docs/design.md, the geometry contract). With ``tiles = (n, m)`` the groove pattern repeats n x m times:
groove space is then ``(x, y) = (n u, m v)`` and the pattern is read at ``(x mod 1, y mod 1)``.

Every surface offers the same methods as ``scenes.model.Plane``: ``frame``, ``to_world``,
``to_groove``, ``intersect`` and ``tessellate``. ``MeshSurface`` (any triangle mesh with uv) lives
in ``scenes.mesh_surface``; all three build on ``scenes.parametric.Parametric``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from scenes.parametric import ExactBase, Parametric


def _as_uv(uv) -> np.ndarray:
    return np.asarray(uv, dtype=np.float64)


@dataclass(frozen=True)
class Sphere(Parametric):
    """A UV sphere. ``u`` runs once around (longitude ``2 pi u`` from +x towards +y), ``v`` from the
    south pole (``v = 0``) to the north pole. ``center`` and ``radius`` in metres."""

    center: tuple[float, float, float]
    radius: float
    height_scale: float
    material: str
    tiles: tuple[int, int] = (1, 1)
    thickness: float = 0.05
    kind: Literal["sphere"] = "sphere"

    @property
    def bend_radius(self) -> float:
        """Radius of curvature (metres): the radius."""
        return self.radius

    @property
    def position_radius(self) -> float:
        """``P = C + R N``: the radius (metres)."""
        return self.radius

    @property
    def world_per_unit(self) -> float:
        """A groove unit is ``2 pi R / n`` around the equator, ``pi R / m`` along a meridian (metres)."""
        return max(2 * math.pi * self.radius / self.tiles[0], math.pi * self.radius / self.tiles[1])

    def normal_turn(self, extent) -> np.ndarray:
        """``N`` turns ``2 pi / n`` per groove unit around (at most: on the equator) and ``pi / m``
        along a meridian (radians)."""
        n, m = self.tiles
        return 2 * np.pi / n * extent[..., 0] + np.pi / m * extent[..., 1]

    def frame(self, uv):
        uv = _as_uv(uv)
        phi, theta = 2 * math.pi * uv[..., 0], math.pi * uv[..., 1]
        sp, cp, st, ct = np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta)
        n = np.stack([st * cp, st * sp, -ct], axis=-1)
        p = np.asarray(self.center) + self.radius * n
        du = 2 * math.pi * self.radius * np.stack([-st * sp, st * cp, np.zeros_like(st)], axis=-1)
        dv = math.pi * self.radius * np.stack([ct * cp, ct * sp, st], axis=-1)
        return p, du, dv, n

    def exact_base(self) -> ExactBase:
        return ExactBase("sphere", tuple(self.center), self.radius)

    def to_groove(self, xyz) -> np.ndarray:
        q = np.asarray(xyz, dtype=np.float64) - np.asarray(self.center)
        r = np.linalg.norm(q, axis=-1)
        u = np.mod(np.arctan2(q[..., 1], q[..., 0]) / (2 * math.pi), 1.0)
        # the centre itself has no direction: call it the south pole rather than NaN
        v = np.arccos(np.clip(-q[..., 2] / np.where(r > 0, r, 1.0), -1, 1)) / math.pi
        h = (r - self.radius) / self.height_scale
        return np.stack([u * self.tiles[0], v * self.tiles[1], h], axis=-1)

    def intersect(self, origin, dirs):
        """``(uv, hit)`` of each ray's first meeting with the base sphere."""
        o = np.asarray(origin, dtype=np.float64) - np.asarray(self.center)
        b = dirs @ o
        disc = b * b - (o @ o - self.radius**2)
        t = np.where(disc >= 0, -b - np.sqrt(np.maximum(disc, 0)), np.inf)
        hit = np.isfinite(t) & (t > 0)
        points = np.asarray(origin) + np.where(hit, t, 0)[..., None] * dirs
        uvh = self.to_groove(points)
        return uvh[..., :2] / np.asarray(self.tiles, dtype=np.float64), hit

    #: 512 x 256: the rasterised base point lies on a chord up to R (2 pi / 512)^2 / 8 inside the
    #: sphere (``scenes.parametric.sagitta`` of a 2 pi R / 512 chord). On the Figure 10 sphere (R 0.1, k = pi R) at 256 x 128 that was 2.9e-5 groove units
    #: (median over base pixels), above the 1e-5 height tolerance: height agreement 3.9 %; at
    #: 512 x 256 82.8 %, at 1024 x 512 96.8 %. Frame time on llvmpipe (2 cores, 160 x 120):
    #: 22 -> 49 -> 95 ms (the plain shader 8 -> 29 -> 84 ms: vertex work). 512 x 256 takes most of
    #: the gain for 2x, not 4x, the llvmpipe frame; on a GPU 262k triangles cost nothing.
    def tessellate(self, detail=(512, 256)):
        return super().tessellate(detail)


@dataclass(frozen=True)
class Cylinder(Parametric):
    """An open cylinder around the +z axis through ``base_center``: ``u`` once around, ``v`` up its
    ``length``. Metres."""

    base_center: tuple[float, float, float]
    radius: float
    length: float
    height_scale: float
    material: str
    tiles: tuple[int, int] = (1, 1)
    thickness: float = 0.05
    kind: Literal["cylinder"] = "cylinder"

    @property
    def bend_radius(self) -> float:
        """Radius of curvature (metres): the radius."""
        return self.radius

    @property
    def position_radius(self) -> float:
        """``P = C + R N + z e_z``, the last term linear: the radius (metres)."""
        return self.radius

    @property
    def world_per_unit(self) -> float:
        """Only the way around bends: ``2 pi R / n`` metres per groove unit."""
        return 2 * math.pi * self.radius / self.tiles[0]

    def normal_turn(self, extent) -> np.ndarray:
        """``N`` turns ``2 pi / n`` per groove unit around, not at all along the axis (radians)."""
        return 2 * np.pi / self.tiles[0] * extent[..., 0]

    def frame(self, uv):
        uv = _as_uv(uv)
        phi = 2 * math.pi * uv[..., 0]
        n = np.stack([np.cos(phi), np.sin(phi), np.zeros_like(phi)], axis=-1)
        p = np.asarray(self.base_center) + self.radius * n + np.stack(
            [np.zeros_like(phi), np.zeros_like(phi), self.length * uv[..., 1]], axis=-1)
        du = 2 * math.pi * self.radius * np.stack([-np.sin(phi), np.cos(phi), np.zeros_like(phi)], axis=-1)
        dv = np.broadcast_to(np.array([0.0, 0.0, self.length]), p.shape).copy()
        return p, du, dv, n

    def exact_base(self) -> ExactBase:
        return ExactBase("cylinder", tuple(self.base_center), self.radius, self.length)

    def to_groove(self, xyz) -> np.ndarray:
        q = np.asarray(xyz, dtype=np.float64) - np.asarray(self.base_center)
        r = np.hypot(q[..., 0], q[..., 1])
        u = np.mod(np.arctan2(q[..., 1], q[..., 0]) / (2 * math.pi), 1.0)
        v = q[..., 2] / self.length
        return np.stack([u * self.tiles[0], v * self.tiles[1], (r - self.radius) / self.height_scale], axis=-1)

    def intersect(self, origin, dirs):
        o = np.asarray(origin, dtype=np.float64) - np.asarray(self.base_center)
        a = dirs[..., 0] ** 2 + dirs[..., 1] ** 2
        b = dirs[..., 0] * o[0] + dirs[..., 1] * o[1]
        c = o[0] ** 2 + o[1] ** 2 - self.radius**2
        disc = b * b - a * c
        safe_a = np.where(a > 0, a, 1.0)
        t = np.where((disc >= 0) & (a > 0), (-b - np.sqrt(np.maximum(disc, 0))) / safe_a, np.inf)
        points = np.asarray(origin) + np.where(np.isfinite(t), t, 0)[..., None] * dirs
        z = points[..., 2] - self.base_center[2]
        hit = np.isfinite(t) & (t > 0) & (z >= 0) & (z <= self.length)
        uvh = self.to_groove(points)
        return uvh[..., :2] / np.asarray(self.tiles, dtype=np.float64), hit

    #: Around the axis as the sphere's u (its chords' sagitta R (2 pi / n)^2 / 8); along it the
    #: cylinder is straight, so few rows are exact.
    def tessellate(self, detail=(512, 16)):
        return super().tessellate(detail)
