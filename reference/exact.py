"""Exact visibility on a curved surface: which warped face a ray meets first (pure numpy; the
chord ray casts are the caller's, ``reference.render``; no shading here).

The reference mesh of a curved surface is made of chords: each face is the chord of one flat
groove-space face whose image under ``surface.to_world`` is the true surface there. Positions and
normals were already computed on that warped face (``reference.newton`` from the chord hit,
``reference.normals``), but *which* face a ray meets was the chord mesh's. The chords lie up to a
sagitta (``SAGITTA_OF_DEPTH`` of the depth) inside the true surface, so every crease, lip apex and
shadow edge of the chord mesh sits about that far from the true one: a displacement proportional
to the depth. Measured on the Figure 10 close-up (docs/geometry.md): the reference saw another
facet than the true surface on 1.1-1.8 % of the interior in-groove pixels at every depth scale,
the method's own error (that fraction falls with the depth) on 0.2 % at s = 1 and 0.08 % at
s = 1/8; and the reference against itself at half its refine length moved by rel_rmse 0.020, all
of it from three such pixels on specular lips.

Here the chord mesh only proposes candidates, and then only to find the hit sooner: the faces
sharing a vertex with the face the chord ray hits. Each candidate's warped face is intersected
exactly (Newton on ``to_world(X0 + a e1 + b e2) = o + t d``, ``(a, b)`` its barycentric
coordinates in groove space: ``reference.newton``, the reference's one solver), and a hit is a
solution with ``0 < t < t_max`` inside its face (``reference.newton.is_hit``).
Then the band search makes that sound: every point of a warped face lies within
``deviation_bound`` of its chord, so within the chord's box and plane slab grown by that much,
and every face whose grown region the ray crosses before the nearest hit found so far is solved
too (``ExactVisibility.band``, on a grid of cells). A ray nearly parallel to a face
(``GRAZING_COS``) may meet its warped face twice, and Newton may take either root: such pairs
are also solved by bracketing the ray's groove-space height over the face's plane
(``solve_grazing``), whose first root is the nearer meeting. So is every pair, at any angle, on
which Newton does not converge within its steps (tests/test_newton.py: 0.9 % of a sphere's rays
at ``|cos|`` 0.1; tests/test_exact_grazing.py just above it): no pair Newton cannot settle is
dropped. A bracketed root counts only where the face's point is on the ray
(``reference.newton.on_ray``): a zero-area face's height is 0 everywhere. No chord point stands
in for a hit: a ray that meets no warped face misses, and a light ray is blocked only by a
warped face it truly meets.

Before the band search the candidates were the chord hit's ring and the first three crossings
of an outer copy of the mesh: on rays that graze the silhouette the true hit lay on a face
among neither (Newton found it on a neighbour, outside that face's range), and the fallback
took the ray's exit 2.3 mm on, a face's centroid 0.5-0.9 mm off the ray, or a miss, one pixel a
view on every Figure 10 view; a light ray that met the chord of its own face just behind its
start (t = -5e-6) was kept as a blocker. tests/test_curved_grazing.py checks both against a ray
marcher of the displaced surface.
"""

from __future__ import annotations

import numpy as np

from reference import newton
from reference.normals import surface_jacobian, warped_normals

#: A candidate whose chord is within this cosine of parallel to the ray is solved by bracketing
#: too (``solve_grazing``): ``GRAZING_SAMPLES`` samples across its box, ``BISECTIONS`` halvings.
#: Below it the ray may meet the warped face twice and Newton may converge to either root, so a
#: converged Newton solution is not enough there. Above it a converged solution is trusted; a
#: pair Newton does not converge on is bracketed whatever its cosine (``first_hits``).
GRAZING_COS, GRAZING_SAMPLES, BISECTIONS = 0.1, 17, 60

#: The band search's fine cells are this many times the median face's box (world); its coarse
#: cells, which only skip empty space, ``COARSE`` fine cells.
CELL_OF_FACE, COARSE = 1.0, 4

#: Each face's deviation bound is taken this many times over, plus this much of the scene's
#: size: the bound is analytic, the factor covers the float rounding of its inputs.
BOUND_SAFETY, BOUND_FLOOR = 2.0, 1e-9

#: Faces binned at a time when building the band search's grids.
GRID_CHUNK = 20000


def deviation_bound(surface, groove_tris: np.ndarray) -> np.ndarray:
    """(F,) upper bound (world) on how far each warped face ``to_world(triangle)`` strays from
    its chord, the flat triangle through its warped corners; ``groove_tris`` (F, 3, 3) in groove
    space. Linear interpolation on a triangle is off by at most ``max |D^2 f [e, e]| / 2`` over
    differences ``e`` of its points, bounded componentwise by its edges' ``(ex, ey, eh)``: the
    surface's ``second_derivative_bound`` (``scenes.parametric.Parametric``) at the face's
    largest ``|h|``."""
    edges = np.abs(groove_tris - np.roll(groove_tris, 1, axis=1)).max(axis=1)
    h = np.abs(groove_tris[:, :, 2]).max(axis=1)
    return 0.5 * surface.second_derivative_bound(edges, h)


class _Grid:
    """The cubic cells of side ``cell`` (world) that each face's region may reach: inside its
    box ``[lo, hi]`` and within ``reach`` of its chord's plane (``normal``, through ``point``;
    all (F, ...)). A point in no listed cell is farther than that from every face; with
    ``lists`` each cell also lists those faces."""

    def __init__(self, lo, hi, normal, point, reach, cell: float, lists: bool = True):
        self.cell = cell
        i0, i1 = np.floor(lo / cell).astype(np.int64), np.floor(hi / cell).astype(np.int64)
        self.base = i0.min(axis=0)
        self.dims = i1.max(axis=0) - self.base + 1
        faces, keys = [], []
        for chunk in range(0, len(lo), GRID_CHUNK):  # bounded memory: a face spans ~30 cells
            f0 = np.arange(chunk, min(chunk + GRID_CHUNK, len(lo)))
            size = i1[f0] - i0[f0] + 1
            count = size.prod(axis=1)
            face = np.repeat(f0, count)
            local = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
            sx, sy = size[face - chunk, 0], size[face - chunk, 1]
            cells = i0[face] + np.stack([local % sx, (local // sx) % sy, local // (sx * sy)], axis=1)
            # the box of a tilted face is mostly air: keep the cells whose centre is within
            # reach plus half the cell's diagonal of the plane
            off = np.abs(np.einsum("ki,ki->k", (cells + 0.5) * cell - point[face], normal[face]))
            keep = off <= reach[face] + 0.5 * np.sqrt(3.0) * cell
            faces.append(face[keep])
            keys.append(self._key(cells[keep]))
        face, key = np.concatenate(faces), np.concatenate(keys)
        if not lists:  # occupancy only
            self.keys = _unique(key)
            return
        order = np.argsort(key)  # a cell's faces are a set: their order within it is free
        key = key[order]
        first = np.flatnonzero(np.concatenate([[True], key[1:] != key[:-1]]))
        self.keys, self.start, self.faces = key[first], np.append(first, len(key)), face[order]

    def _key(self, cells: np.ndarray) -> np.ndarray:
        c = cells - self.base
        return (c[:, 2] * self.dims[1] + c[:, 1]) * self.dims[0] + c[:, 0]

    def cell_of(self, points: np.ndarray) -> np.ndarray:
        """Index into ``keys`` of each point's cell, -1 where none is listed."""
        cells = np.floor(points / self.cell).astype(np.int64)
        inside = np.all((cells >= self.base) & (cells < self.base + self.dims), axis=1)
        key = self._key(np.where(inside[:, None], cells, self.base))
        at = np.minimum(np.searchsorted(self.keys, key), len(self.keys) - 1)
        return np.where(inside & (self.keys[at] == key), at, -1)

    def faces_in(self, at: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(row, face)`` pairs: the faces listed in cells ``at`` (indices from ``cell_of``)."""
        lo, hi = self.start[at], self.start[at + 1]
        count = hi - lo
        within = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
        return np.repeat(np.arange(len(at)), count), self.faces[np.repeat(lo, count) + within]


def _unique(a: np.ndarray) -> np.ndarray:
    """Sorted distinct values of an integer array (numpy's hashing ``unique`` was 10x slower
    on the band search's millions of pairs)."""
    a = np.sort(a)
    return a[np.concatenate([[True], a[1:] != a[:-1]])] if len(a) else a


def _slab(o: np.ndarray, d: np.ndarray, lo: np.ndarray, hi: np.ndarray):
    """``(t_in, t_out)`` of rays ``o + t d`` through boxes ``[lo, hi]`` (all (K, 3))."""
    # a zero component becomes a tiny one: the slab's t is then +-huge, inside it for every t
    # or for none, as a ray parallel to it
    inv = 1.0 / np.where(d == 0, 1e-300, d)
    a = (lo - o) * inv
    b = (hi - o) * inv
    return np.minimum(a, b).max(axis=1), np.maximum(a, b).min(axis=1)


class ExactVisibility:
    """First hits of rays on the true grooved surface of ``mesh`` (a ``GroovedMesh`` of a curved
    ``surface``)."""

    def __init__(self, surface, mesh):
        self.surface = surface
        self.mesh = mesh
        faces = mesh.faces
        self.x0 = mesh.groove_vertices[faces[:, 0]]
        self.e1 = mesh.groove_vertices[faces[:, 1]] - self.x0
        self.e2 = mesh.groove_vertices[faces[:, 2]] - self.x0
        n_g = np.cross(self.e1, self.e2)
        self.n_groove = n_g / np.maximum(np.linalg.norm(n_g, axis=1, keepdims=True), 1e-300)
        # vertex -> faces (CSR)
        order = np.argsort(faces.reshape(-1), kind="stable")
        self._vf_faces = order // 3
        self._vf_start = np.searchsorted(faces.reshape(-1)[order], np.arange(len(mesh.vertices) + 1))
        # Every point of a warped face lies within its deviation bound of its chord, so inside
        # the chord's box grown by that bound: the band search's boxes.
        chords = mesh.vertices[faces]
        n_w = np.cross(chords[:, 1] - chords[:, 0], chords[:, 2] - chords[:, 0])
        # a degenerate chord (a pole's) has no direction: 0, i.e. parallel to every ray
        self.chord_normal = n_w / np.maximum(np.linalg.norm(n_w, axis=1, keepdims=True), 1e-300)
        scale = float(np.abs(mesh.vertices).max())
        grow = BOUND_SAFETY * deviation_bound(surface, mesh.groove_vertices[faces]) + BOUND_FLOOR * scale
        self.box_lo = chords.min(axis=1) - grow[:, None]
        self.box_hi = chords.max(axis=1) + grow[:, None]
        self.bounds = (self.box_lo.min(axis=0), self.box_hi.max(axis=0))
        cell = CELL_OF_FACE * float(np.median((self.box_hi - self.box_lo).max(axis=1)))
        # A sample stands for the ray within half a cell of it: the fine cells hold the faces'
        # regions grown by half a fine cell, the coarse ones by half a coarse cell.
        self.grow = grow
        self.fine, self.coarse = (
            _Grid(self.box_lo - c / 2, self.box_hi + c / 2, self.chord_normal, chords[:, 0], grow + c / 2, c, lists)
            for c, lists in ((cell, True), (COARSE * cell, False)))

    # -- candidates -------------------------------------------------------------------------

    def ring(self, ray: np.ndarray, face: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(ray, face)`` pairs: every face sharing a vertex with the given ``face`` of each ``ray``."""
        verts = self.mesh.faces[face].reshape(-1)
        owner = np.repeat(ray, 3)
        counts = self._vf_start[verts + 1] - self._vf_start[verts]
        starts = np.repeat(self._vf_start[verts], counts)
        within = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
        return np.repeat(owner, counts), self._vf_faces[starts + within]

    def band(self, o: np.ndarray, d: np.ndarray, t_end: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(ray, face)``: every face whose warped face ray ``o + t d`` can meet for ``0 < t <
        t_end``, i.e. whose grown region (box and plane slab) it crosses there: sound, since
        each region holds its warped face. The ray is sampled every coarse cell to skip empty
        space, then every fine cell within the occupied coarse ones; each sample stands for the
        ray within half a cell, and each grid lists the regions grown by half its cell."""
        t0, t1 = _slab(o, d, np.broadcast_to(self.bounds[0], o.shape), np.broadcast_to(self.bounds[1], o.shape))
        t0, t1 = np.maximum(t0, 0.0), np.minimum(t1, t_end)
        live = np.flatnonzero(t1 > t0)
        if len(live) == 0:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        # one coarse cell of length along the ray, in its t
        step = self.coarse.cell / np.linalg.norm(d, axis=1)
        count = np.ceil((t1[live] - t0[live]) / step[live]).astype(np.int64)
        ray = np.repeat(live, count)
        j = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
        t = t0[ray] + (j + 0.5) * step[ray]
        occupied = self.coarse.cell_of(o[ray] + t[:, None] * d[ray]) >= 0
        ray, t = ray[occupied], t[occupied] - 0.5 * step[ray[occupied]]
        # COARSE fine samples per coarse interval, one fine cell apart, up to t_end
        ray = np.repeat(ray, COARSE)
        fine = step[ray] / COARSE
        t = np.repeat(t, COARSE) + (np.tile(np.arange(COARSE), len(ray) // COARSE) + 0.5) * fine
        near = t - 0.5 * fine < t_end[ray]
        ray, t = ray[near], t[near]
        at = self.fine.cell_of(o[ray] + t[:, None] * d[ray])
        ray, at = ray[at >= 0], at[at >= 0]
        # consecutive samples often share a cell
        visit = _unique(ray * len(self.fine.keys) + at)
        row, face = self.fine.faces_in(visit % len(self.fine.keys))
        pairs = _unique(visit[row] // len(self.fine.keys) * len(self.mesh.faces) + face)
        ray, face = pairs // len(self.mesh.faces), pairs % len(self.mesh.faces)
        # the ray must cross the face's box, and its plane's slab of the grown half-width, in (0, t_end)
        t_in, t_out = _slab(o[ray], d[ray], self.box_lo[face], self.box_hi[face])
        t_in, t_out = np.maximum(t_in, 0.0), np.minimum(t_out, t_end[ray])
        keep = t_out >= t_in
        ray, face, t_in, t_out = ray[keep], face[keep], t_in[keep], t_out[keep]
        n, p0 = self.chord_normal[face], self.mesh.vertices[self.mesh.faces[face, 0]]
        side_in = np.einsum("ki,ki->k", o[ray] + np.minimum(t_in, 1e300)[:, None] * d[ray] - p0, n)
        side_out = np.einsum("ki,ki->k", o[ray] + np.minimum(t_out, 1e300)[:, None] * d[ray] - p0, n)
        g = self.grow[face]
        keep = ~(((side_in > g) & (side_out > g)) | ((side_in < -g) & (side_out < -g)))
        return ray[keep], face[keep]

    # -- exact intersection -----------------------------------------------------------------

    def solve(self, o: np.ndarray, d: np.ndarray, face: np.ndarray):
        """``(a, b, t, ok)``: ray ``o + t d`` against the warped face ``face`` (all (K, ...)),
        by ``reference.newton.solve`` from the face's centroid (``ok``: its convergence rule;
        whether inside the face is ``reference.newton.is_hit``'s)."""
        x0, e1, e2 = self.x0[face], self.e1[face], self.e2[face]
        ab = np.full((len(face), 2), 1.0 / 3.0)
        centroid = self.surface.to_world(x0 + (e1 + e2) / 3.0)
        t = np.einsum("ki,ki->k", centroid - o, d)
        return newton.solve(self.surface, o, d, x0, e1, e2, ab, t)

    def solve_grazing(self, o: np.ndarray, d: np.ndarray, face: np.ndarray, t0: np.ndarray, t1: np.ndarray):
        """``(a, b, t, ok)`` as ``solve``, for rays nearly parallel to their face, which may meet
        its warped face twice within it (Newton from the centroid then takes either root, or
        none), and for any pair Newton did not converge on: the first root in ``[t0, t1]`` of the ray's groove-space height over the face's
        plane, ``phi(t) = n_g . (to_groove(o + t d) - X0)``, bracketed by ``GRAZING_SAMPLES``
        samples and bisected. Every root found is returned as its own row (``ray`` index into
        the inputs first): the caller keeps the nearest inside its face."""
        surface = self.surface
        k = len(face)
        ts = t0[:, None] + (t1 - t0)[:, None] * np.linspace(0.0, 1.0, GRAZING_SAMPLES)[None]
        x0, n_g = self.x0[face], self.n_groove[face]
        centre = x0 + (self.e1[face] + self.e2[face]) / 3.0

        def phi(row, t):
            g = surface.to_groove(o[row] + t[:, None] * d[row])
            if surface.wraps[0]:  # u meets itself: read the point on the face's side of the seam
                n = surface.tiles[0]
                g[:, 0] -= n * np.round((g[:, 0] - centre[row, 0]) / n)
            return np.einsum("ki,ki->k", g - x0[row], n_g[row]), g

        rows = np.repeat(np.arange(k), GRAZING_SAMPLES)
        f, _ = phi(rows, ts.reshape(-1))
        f = f.reshape(k, GRAZING_SAMPLES)
        row, j = np.nonzero(np.sign(f[:, :-1]) * np.sign(f[:, 1:]) <= 0)
        lo, hi, f_lo = ts[row, j], ts[row, j + 1], f[row, j]
        for _ in range(BISECTIONS):
            mid = 0.5 * (lo + hi)
            f_mid, _ = phi(row, mid)
            left = np.sign(f_mid) * np.sign(f_lo) <= 0
            hi, lo, f_lo = np.where(left, mid, hi), np.where(left, lo, mid), np.where(left, f_lo, f_mid)
        t = 0.5 * (lo + hi)
        _, g = phi(row, t)
        # barycentric coordinates of the groove-space point in the face's plane
        e1, e2 = self.e1[face[row]], self.e2[face[row]]
        q = g - x0[row]
        g11, g12, g22 = (np.einsum("ki,ki->k", a, b) for a, b in ((e1, e1), (e1, e2), (e2, e2)))
        q1, q2 = np.einsum("ki,ki->k", q, e1), np.einsum("ki,ki->k", q, e2)
        det = g11 * g22 - g12 * g12
        ok = np.abs(det) > 1e-300
        safe = np.where(ok, det, 1.0)
        ab = np.stack([(q1 * g22 - q2 * g12) / safe, (q2 * g11 - q1 * g12) / safe], axis=1)
        # a sign change is a root only where the face's point at (a, b) is on the ray (Newton's
        # convergence rule): phi also changes sign where the plane is meaningless (a zero-area
        # face of the CSG mesh, whose normal is rounding) or where to_groove jumps
        p = surface.to_world(x0[row] + ab[:, :1] * e1 + ab[:, 1:] * e2)
        ok &= newton.on_ray(o[row], p, p - (o[row] + t[:, None] * d[row]))
        return row, ab, t, ok

    def first_hits(self, o: np.ndarray, d: np.ndarray, chord_face: np.ndarray, t_max: np.ndarray) -> dict[str, np.ndarray]:
        """Nearest exact hit in ``(0, t_max)`` of each ray ``o + t d`` (arrays (N, 3)), given the
        face its chord ray hits (``chord_face``, -1 where none). Returns ``face`` (-1: no hit),
        ``t``, ``point`` (world), ``xyh`` (groove space), ``normal`` (unit world normal of the
        warped face).

        A hit is a Newton solution with ``0 < t < t_max`` inside its face, the nearest of those
        found on the candidates: first the faces around the chord hit, where the hit nearly
        always is; then every face the ray can meet before that (``band``), so that no face the
        true surface's ray crosses is left out, grazing rays included."""
        n = len(d)
        best_t = np.full(n, np.inf)
        found, done = [], np.zeros(0, np.int64)
        has = chord_face >= 0
        for stage in range(2):
            if stage == 0:
                ray, face = self.ring(np.flatnonzero(has), chord_face[has])
            else:
                ray, face = self.band(o, d, np.minimum(best_t, t_max))
            key = _unique(ray * len(self.mesh.faces) + face)
            if len(done):  # pairs solved at an earlier stage
                at = np.minimum(np.searchsorted(done, key), len(done) - 1)
                key = key[done[at] != key]
            done = _unique(np.concatenate([done, key]))
            ray, face = key // len(self.mesh.faces), key % len(self.mesh.faces)
            ab, t, ok = self.solve(o[ray], d[ray], face)
            cos = np.abs(np.einsum("ki,ki->k", d[ray], self.chord_normal[face])) / np.linalg.norm(d[ray], axis=1)
            # bracketed: grazing pairs (either root, or none, from Newton) and every pair Newton
            # did not settle, whatever its angle: a ray just above GRAZING_COS may need more
            # steps than Newton takes (tests/test_exact_grazing.py), and dropping it would lose
            # its hit
            grazing = np.flatnonzero((cos < GRAZING_COS) | ~ok)
            if len(grazing):
                t_in, t_out = _slab(o[ray[grazing]], d[ray[grazing]], self.box_lo[face[grazing]], self.box_hi[face[grazing]])
                t_in = np.maximum(t_in, 0.0)
                t_out = np.minimum(t_out, np.minimum(t_max[ray[grazing]], 1e300))
                live = t_out > t_in
                g = grazing[live]
                row, ab_g, t_g, ok_g = self.solve_grazing(o[ray[g]], d[ray[g]], face[g], t_in[live], t_out[live])
                key = np.concatenate([key, key[g][row]])
                ray, face = key // len(self.mesh.faces), key % len(self.mesh.faces)
                ab, t, ok = np.concatenate([ab, ab_g]), np.concatenate([t, t_g]), np.concatenate([ok, ok_g])
            inside = newton.is_hit(ab, t, ok, t_max[ray])
            np.minimum.at(best_t, ray[inside], t[inside])
            found.append((key[inside], ab[inside], t[inside]))
        key, ab, t = (np.concatenate(x) for x in zip(*found))
        order = np.argsort(key, kind="stable")
        key, ab, t = key[order], ab[order], t[order]
        ray, face = key // len(self.mesh.faces), key % len(self.mesh.faces)
        win = t == best_t[ray]
        best_face = np.full(n, -1)
        best_ab = np.zeros((n, 2))
        # lowest face index among exact ties (a ray through a shared vertex): assign in reverse
        pick = np.flatnonzero(win)[::-1]
        best_face[ray[pick]] = face[pick]
        best_ab[ray[pick]] = ab[pick]
        hit = best_face >= 0
        f = np.where(hit, best_face, 0)
        xyh = self.x0[f] + best_ab[:, :1] * self.e1[f] + best_ab[:, 1:] * self.e2[f]
        point = np.where(hit[:, None], self.surface.to_world(xyh), np.nan)
        normal = warped_normals(surface_jacobian(self.surface, xyh), self.n_groove[f])
        return {"face": best_face, "t": np.where(hit, best_t, np.inf), "point": point, "xyh": xyh,
                "normal": np.where(hit[:, None], normal, 0.0)}


__all__ = ["ExactVisibility", "deviation_bound"]
