"""The surface interface (``Surface``) and the machinery every curved surface shares
(``scenes.surfaces``' sphere and cylinder, ``scenes.mesh_surface``'s triangle mesh): groove space
<-> surface uv, the Jacobian, and the tessellated base mesh. Its own module so that the surface
modules import it and not each other.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Protocol

import numpy as np


def sagitta(radius, chord):
    """The sagitta rule: how far (metres) a chord of length ``chord`` (metres) lies inside an arc
    of radius ``radius`` (metres) at most, ``chord^2 / (8 radius)``; 0 where the radius is inf.
    It is the rule's second-order form: the exact ``R - sqrt(R^2 - c^2 / 4)`` is larger by a
    fraction ``(c / 2R)^2 / 4`` to leading order, below 1e-6 for the chords the reference and the
    base meshes use (``c / R`` of 1e-2 or less), and the second-order form inverts in closed form
    (``chord_of_sagitta``)."""
    return np.asarray(chord, dtype=np.float64) ** 2 / (8 * np.asarray(radius, dtype=np.float64))


def chord_of_sagitta(radius: float, sagitta: float) -> float:
    """The longest chord (metres) of an arc of radius ``radius`` (metres) whose sagitta
    (``sagitta``) is at most ``sagitta`` metres: ``sqrt(8 radius sagitta)``; inf on a flat arc."""
    return math.sqrt(8 * radius * sagitta)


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

    def exact_base(self) -> "ExactBase | None":
        """The surface in the closed form the shader intersects its pixel rays with (``ExactBase``),
        or None where the rasterised ``tessellate()`` is the surface itself (a plane, a mesh)."""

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

    def fold_edges(self) -> np.ndarray:
        """(E, 2, 2): segments in uv across which ``to_world`` kinks (a mesh's folds), where the
        reference splits its faces; none on a smooth surface."""

    def normal_turn(self, extent) -> np.ndarray:
        """(...,): an upper bound (radians) on the angle the base normal ``N`` turns between two
        points whose groove-space differences along x and y are at most ``extent`` (..., 2)."""

    def second_derivative_bound(self, extent, height) -> np.ndarray:
        """(...,): an upper bound (metres) on ``|D^2 to_world [e, e]|`` over groove-space
        differences ``e`` bounded componentwise by ``extent`` (..., 3) at heights ``|h| <= height``
        (...,), on one piece of the reference's mesh (faces are split at ``fold_edges``)."""

    def chord_length(self, sagitta: float) -> float:
        """The longest groove-space edge (groove units) whose chord on the base surface lies
        within ``sagitta`` metres of it (``scenes.parametric.sagitta``); inf on a flat surface."""

    def cell_maxima(self, f: Callable, resolution: tuple[int, int]) -> np.ndarray:
        """(nv, nu, C): the largest of ``f`` (uv (..., 2) -> (..., C), a function of the
        surface's linearisation ``shader_jacobian``) over the places on the surface that read
        each cell of a ``resolution = (nu, nv)`` grid over one tile (every tile's copy of it)."""


@dataclass(frozen=True)
class ExactBase:
    """A base surface the shader meets exactly rather than on its tessellation: a sphere of
    ``radius`` around ``center``, or an open cylinder of ``radius`` around the +z axis through
    ``center`` from ``z = center.z`` to ``center.z + length`` (metres). ``shape`` names it to the
    shader (``realtime/shaders/exact_base.glsl``: the define ``BASE_SPHERE`` or ``BASE_CYLINDER``).

    Why: a tessellation's triangles are chords. The base point a pixel ray meets on them lies up
    to the chords' sagitta inside the surface (the 512 x 256 sphere of Figure 10: 3.8e-6 m, 1.2e-5
    groove units, median 7.2e-6: every base pixel's height off by more than the 1e-5 tolerance),
    further along the ray at grazing angles, and the uv interpolated over a triangle is not the uv
    of the point (the map is not linear: near a pole a chord triangle interpolates u across a whole
    column, 1/512 of the way around). So the shader casts the pixel's ray onto this surface, from
    the rasterised point (a few micrometres off it, so the quadratic's small root has no
    cancellation), and takes the point's uv and frame in closed form. The rasteriser draws the
    tessellation pushed out to enclose the surface (``enclosing``), so that every ray that meets
    the surface meets a triangle first; a ray that meets a triangle but not the surface is none of
    its pixels."""

    shape: str
    center: tuple[float, float, float]
    radius: float
    length: float = 0.0

    def _core(self, points: np.ndarray) -> np.ndarray:
        """Points relative to the sphere's centre, or to the cylinder's axis (their xy alone)."""
        q = np.asarray(points, dtype=np.float64) - np.asarray(self.center, dtype=np.float64)
        return q if self.shape == "sphere" else q * (1.0, 1.0, 0.0)

    def enclosing(self, mesh: dict) -> dict:
        """``mesh`` (``tessellate``'s dict, vertices on the surface) with its vertices pushed out
        along the radius until every triangle lies outside the surface. A triangle inscribed in a
        sphere (a cylinder's, projected along the axis, in a circle) of radius R with longest edge
        a comes no closer to the centre (axis) than ``sqrt(R^2 - a^2 / 3)``: where its
        circumcentre lies inside it, the plane's distance ``sqrt(R^2 - rho^2)`` with circumradius
        ``rho <= a / sqrt(3)`` (the angle opposite the longest edge is at least 60 degrees);
        where it lies outside, the nearest point is on an edge, a chord no longer than ``a``. So
        scaling the radius by ``R / sqrt(R^2 - a^2 / 3)`` encloses the surface (Figure 10's sphere
        at 512 x 256: 5.0e-6 m out), and 16 float32 roundings of the coordinates more keep the
        stored vertices outside."""
        positions = np.asarray(mesh["position"], dtype=np.float64)
        q = self._core(positions)
        corners = q[np.asarray(mesh["triangles"])]
        longest = max(float(np.linalg.norm(corners[:, i] - corners[:, (i + 1) % 3], axis=-1).max()) for i in range(3))
        r = self.radius
        rounding = 16 * 2.0**-24 * (float(np.abs(positions).max()) + r)
        scale = r / math.sqrt(r * r - longest**2 / 3) + rounding / r
        return {**mesh, "position": positions + (scale - 1.0) * q}


class Parametric:
    """Shared machinery: groove space <-> surface uv, and the tessellated base mesh."""

    tiles: tuple[int, int]
    height_scale: float
    #: Whether u (v) meets itself: u = 1 is u = 0 on a sphere or a cylinder.
    wraps: tuple[bool, bool] = (True, False)
    #: Whether ``to_world`` is affine on each piece of the reference's flat mesh (a plane, a flat
    #: triangle mesh): then warped flat faces stay flat and their own normals are exact.
    piecewise_affine: bool = False
    #: The radius ``r`` (metres) with ``|D^2 P [e, e]| <= r normal_turn(e)^2``: ``P = C + R N`` on
    #: a sphere or a cylinder, so ``R``; 0 where ``P`` is affine on each piece (a mesh).
    position_radius: float = 0.0
    #: The largest world length (metres) of one groove unit along a direction in which the
    #: surface bends: the chord ``chord_length`` measures is that many metres per groove unit.
    world_per_unit: float

    def frame(self, uv):  # pragma: no cover - each surface defines it
        raise NotImplementedError

    def normal_turn(self, extent) -> np.ndarray:  # pragma: no cover - each surface defines it
        raise NotImplementedError

    def exact_base(self) -> ExactBase | None:
        """None: the tessellation is the surface (each surface with a closed form says so)."""
        return None

    def fold_edges(self) -> np.ndarray:
        """A sphere or a cylinder is smooth: no folds."""
        return np.zeros((0, 2, 2))

    def second_derivative_bound(self, extent, height) -> np.ndarray:
        """For ``f = P + k h N``: ``D^2 f = D^2 P + k h D^2 N + 2 k dh D N``, with ``|D N[e]| <=
        turn`` and ``|D^2 N[e, e]| <= turn^2`` (``turn = normal_turn(e)``: N turns along great
        circles on a sphere, circles on a cylinder, and at most that fast between a mesh's vertex
        normals) and ``|D^2 P[e, e]| <= position_radius turn^2``: so ``(r + k h) turn^2 + 2 k eh turn``."""
        extent = np.asarray(extent, dtype=np.float64)
        turn = self.normal_turn(extent[..., :2])
        k = self.height_scale
        return (self.position_radius + k * height) * turn**2 + 2 * k * extent[..., 2] * turn

    def chord_length(self, sagitta: float) -> float:
        """The chord's sagitta on the bend radius, over the world length of a groove unit where
        the surface bends fastest."""
        return chord_of_sagitta(self.bend_radius, sagitta) / self.world_per_unit

    #: Points per cell side at which ``cell_maxima`` samples a sphere or a cylinder (its corners
    #: included): their travel (``scenes.geometry.travel_per_height``) grows monotonically
    #: towards each pole or not at all, so a cell's corners bound it.
    CELL_SAMPLES = 3

    def cell_maxima(self, f: Callable, resolution: tuple[int, int]) -> np.ndarray:
        """``f`` at ``CELL_SAMPLES`` x ``CELL_SAMPLES`` points of each cell, in every tile."""
        nu, nv = resolution
        tiles = np.asarray(self.tiles)
        s = np.linspace(0.0, 1.0, self.CELL_SAMPLES)
        su, sv = np.meshgrid(s, s)
        offsets = np.stack([su.ravel(), sv.ravel()], axis=-1)  # (S, 2) inside a cell
        iu, iv = np.meshgrid(np.arange(nu), np.arange(nv))
        cell = np.stack([iu, iv], axis=-1)[..., None, :]  # (nv, nu, 1, 2)
        pattern = (cell + offsets) / (nu, nv)  # (nv, nu, S, 2)
        out = None
        for tu in range(tiles[0]):
            for tv in range(tiles[1]):
                uv = (pattern + (tu, tv)) / tiles
                t = f(uv).max(axis=-2)
                out = t if out is None else np.maximum(out, t)
        return out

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
        """The exact Jacobian: the shader takes a sphere's or a cylinder's frame in closed form at
        the exact base point (``ExactBase``) and a mesh's from its triangle's own map with the
        interpolated normal (``MeshSurface.tessellate``), as ``jacobian_at`` does."""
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
