"""Exact visibility on a curved surface: which warped face a ray meets first (pure numpy plus
Mitsuba ray casts; no shading here).

The reference mesh of a curved surface is made of chords: each face is the chord of one flat
groove-space face whose image under ``surface.to_world`` is the true surface there. Positions and
normals were already computed on that warped face (``reference.render.exact_hits``,
``reference.normals``), but *which* face a ray meets was the chord mesh's. The chords lie up to a
sagitta (``SAGITTA_OF_DEPTH`` of the depth) inside the true surface, so every crease, lip apex and
shadow edge of the chord mesh sits about that far from the true one: a displacement proportional
to the depth. Measured on the Figure 10 close-up (docs/geometry.md): the reference saw another
facet than the true surface on 1.1-1.8 % of the interior in-groove pixels at every depth scale,
the method's own error (that fraction falls with the depth) on 0.2 % at s = 1 and 0.08 % at
s = 1/8; and the reference against itself at half its refine length moved by rel_rmse 0.020, all
of it from three such pixels on specular lips.

Here the chord mesh only proposes candidates: the face the chord ray hits, the faces where the
ray crosses an *outer* copy of the mesh (vertices pushed out along the base normal by twice the
largest sagitta, so that it encloses the true surface: rays that pass just above a chord lip apex
but meet the true one), and every face sharing a vertex with those. Each candidate's warped face
is intersected exactly (Newton on ``to_world(X0 + a e1 + b e2) = o + t d``, ``(a, b)`` its
barycentric coordinates in groove space), and the nearest solution inside its face wins.
What this does not see: a true hit more than one ring of faces away from both the chord hit and
the first ``OUTER_CROSSINGS`` crossings of the outer mesh (a ray grazing several lip apexes in a
row within a sagitta of each).
"""

from __future__ import annotations

import numpy as np

from reference.mitsuba_scene import dr, each_ray, float_buffer, mi, to_numpy, uint_buffer, vec
from reference.normals import surface_jacobian, warped_normals

#: The outer mesh lies this many largest sagittas outside the chord mesh.
OUTER_MARGIN = 2.0

#: How many crossings of the outer mesh, nearest first, propose candidates.
OUTER_CROSSINGS = 3

#: Newton steps with the Jacobian taken once at the face's centroid (a warped face is flat to
#: its chord angle, ~1e-2: each step gains about two digits), then full steps.
CHORD_STEPS, FULL_STEPS = 4, 2

#: A solution counts as inside its face within this much of barycentric coordinate, so that
#: rays through a shared edge find at least one face.
BARY_TOL = 1e-9


def max_sagitta(surface, refine: float) -> float:
    """Upper bound (world) on how far a warped face strays from its chord, for edges of at most
    ``refine`` groove units: ``chord^2 / (8 R)`` with the fastest direction's chord."""
    if surface.kind == "mesh":
        # P is flat on each triangle; the offset bends with the normals as a cylinder's of the
        # radius over which they turn would (as reference.csg.refine_length reads it)
        radius, world_per_unit = surface.bend_radius, surface.world_per_unit
    else:
        radius = surface.radius
        world_per_unit = max(2 * np.pi * surface.radius / min(surface.tiles),
                             getattr(surface, "length", 0.0) / surface.tiles[1])
    chord = refine * world_per_unit
    return chord**2 / (8 * radius)


class ExactVisibility:
    """First hits of rays on the true grooved surface of ``mesh`` (a ``GroovedMesh`` of a curved
    surface refined to ``refine``)."""

    def __init__(self, surface, mesh, refine: float):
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
        uv = mesh.groove_vertices[:, :2] / np.asarray(surface.tiles, dtype=np.float64)
        _, _, _, base_n = surface.frame(uv)
        self.margin = OUTER_MARGIN * max_sagitta(surface, refine)
        outer = mesh.vertices + self.margin * base_n
        props = mi.Properties()
        shape = mi.Mesh("outer", len(outer), len(faces), props=props, has_vertex_normals=False,
                        has_vertex_texcoords=False)
        params = mi.traverse(shape)
        params["vertex_positions"] = float_buffer(outer)
        params["faces"] = uint_buffer(faces)
        params.update()
        self.outer_scene = mi.load_dict({"type": "scene", "outer": shape})

    # -- candidates -------------------------------------------------------------------------

    def ring(self, ray: np.ndarray, face: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(ray, face)`` pairs: every face sharing a vertex with the given ``face`` of each ``ray``."""
        verts = self.mesh.faces[face].reshape(-1)
        owner = np.repeat(ray, 3)
        counts = self._vf_start[verts + 1] - self._vf_start[verts]
        starts = np.repeat(self._vf_start[verts], counts)
        within = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
        return np.repeat(owner, counts), self._vf_faces[starts + within]

    def outer_crossings(self, o: np.ndarray, d: np.ndarray, t_max: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(ray, face)`` of the first ``OUTER_CROSSINGS`` crossings of the outer mesh before ``t_max``."""
        n = len(d)
        rays, faces = [], []
        t_from = np.zeros(n)
        alive = np.ones(n, dtype=bool)
        for _ in range(OUTER_CROSSINGS):
            idx = np.flatnonzero(alive)
            if len(idx) == 0:
                break
            start = o[idx] + t_from[idx, None] * d[idx]
            cast = each_ray(self._outer_hit, start, d[idx])
            valid = cast["hit"]
            t = t_from[idx] + np.where(valid, cast["t"], np.inf)
            ok = valid & (t < t_max[idx])
            prim = cast["prim"]
            rays.append(idx[ok])
            faces.append(prim[ok])
            # step past the crossing by a small fraction of the margin
            t_from[idx] = t + 1e-3 * self.margin
            alive[idx] = ok
        if not rays:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        return np.concatenate(rays), np.concatenate(faces)

    def _outer_hit(self, o: np.ndarray, d: np.ndarray) -> dict[str, np.ndarray]:
        si = self.outer_scene.ray_intersect(mi.Ray3f(vec(o, mi.Point3f), vec(d)))
        return {"hit": to_numpy(si.is_valid(), bool), "t": to_numpy(si.t), "prim": to_numpy(si.prim_index, np.int64)}

    # -- exact intersection -----------------------------------------------------------------

    def solve(self, o: np.ndarray, d: np.ndarray, face: np.ndarray):
        """``(a, b, t, ok)``: ray ``o + t d`` against the warped face ``face`` (all (K, ...)),
        ``ok`` where Newton converged (whether inside the face is for the caller)."""
        surface = self.surface
        x0, e1, e2 = self.x0[face], self.e1[face], self.e2[face]
        k = len(face)
        ab = np.full((k, 2), 1.0 / 3.0)
        centroid = surface.to_world(x0 + (e1 + e2) / 3.0)
        t = np.einsum("ki,ki->k", centroid - o, d)

        def residual(ab, t):
            x = x0 + ab[:, :1] * e1 + ab[:, 1:] * e2
            return x, surface.to_world(x) - (o + t[:, None] * d)

        def system(x):
            jac = surface_jacobian(surface, x)
            return np.stack([np.einsum("kij,kj->ki", jac, e1), np.einsum("kij,kj->ki", jac, e2), -d], axis=-1)

        x, f = residual(ab, t)
        m = system(x)
        ok = np.abs(np.linalg.det(m)) > 1e-300
        for step in range(CHORD_STEPS + FULL_STEPS):
            if step >= CHORD_STEPS:
                m = system(x)
                ok &= np.abs(np.linalg.det(m)) > 1e-300
            delta = np.zeros((k, 3))
            delta[ok] = np.linalg.solve(m[ok], -f[ok][..., None])[..., 0]
            ab, t = ab + delta[:, :2], t + delta[:, 2]
            x, f = residual(ab, t)
        scale = np.maximum(np.linalg.norm(o, axis=1), np.linalg.norm(x0, axis=1)) + 1.0
        ok &= np.all(np.isfinite(f), axis=1) & (np.linalg.norm(f, axis=1) <= 1e-11 * scale)
        return ab, t, ok

    def first_hits(self, o: np.ndarray, d: np.ndarray, chord_face: np.ndarray, chord_t: np.ndarray,
                   t_max: np.ndarray) -> dict[str, np.ndarray]:
        """Nearest exact hit in ``(0, t_max)`` of each ray ``o + t d`` (arrays (N, 3)), given its
        chord hit (``chord_face`` -1 where none). Returns ``face`` (-1: no hit), ``t``, ``point``
        (world), ``xyh`` (groove space), ``normal`` (unit world normal of the warped face),
        ``chord_only`` (the chord mesh was hit but no candidate: kept as the chord's face)."""
        n = len(d)
        has = chord_face >= 0
        r0, f0 = self.ring(np.flatnonzero(has), chord_face[has])
        r1, f1 = self.outer_crossings(o, d, np.where(has, chord_t, t_max) * (1 + 1e-9) + self.margin)
        r2, f2 = self.ring(r1, f1)
        pairs = np.unique(np.concatenate([r0, r2]) * len(self.mesh.faces) + np.concatenate([f0, f2]))
        ray, face = pairs // len(self.mesh.faces), pairs % len(self.mesh.faces)
        ab, t, ok = self.solve(o[ray], d[ray], face)
        inside = ok & (ab[:, 0] >= -BARY_TOL) & (ab[:, 1] >= -BARY_TOL) & (ab.sum(1) <= 1 + BARY_TOL)
        inside &= (t > 0) & (t < t_max[ray])
        best_t = np.full(n, np.inf)
        np.minimum.at(best_t, ray[inside], t[inside])
        win = inside & (t == best_t[ray])
        best_face = np.full(n, -1)
        best_ab = np.zeros((n, 2))
        # lowest face index among exact ties (a ray through a shared vertex): assign in reverse
        order = np.flatnonzero(win)[::-1]
        best_face[ray[order]] = face[order]
        best_ab[ray[order]] = ab[order]
        chord_only = has & (best_face < 0) & (chord_t < t_max)
        if chord_only.any():
            # no candidate took it: the chord's face, at its warped face's Newton point
            idx = np.flatnonzero(chord_only)
            ab_c, t_c, ok_c = self.solve(o[idx], d[idx], chord_face[idx])
            best_ab[idx] = np.where(ok_c[:, None], ab_c, 1.0 / 3.0)
            best_t[idx] = np.where(ok_c, t_c, chord_t[idx])
            best_face[idx] = chord_face[idx]
        hit = best_face >= 0
        f = np.where(hit, best_face, 0)
        xyh = self.x0[f] + best_ab[:, :1] * self.e1[f] + best_ab[:, 1:] * self.e2[f]
        point = np.where(hit[:, None], self.surface.to_world(xyh), np.nan)
        normal = warped_normals(surface_jacobian(self.surface, xyh), self.n_groove[f])
        return {"face": best_face, "t": np.where(hit, best_t, np.inf), "point": point, "xyh": xyh,
                "normal": np.where(hit[:, None], normal, 0.0), "chord_only": chord_only}


__all__ = ["ExactVisibility", "max_sagitta", "dr"]
