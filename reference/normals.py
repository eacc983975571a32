"""Exact shading normals for the reference mesh of a curved surface (pure numpy, no Mitsuba).

On a curved surface the warped CSG mesh is made of chords: a face's own normal deviates from the
true grooved surface's normal by about half the angle its chord spans (on the Figure 10 sphere, at
the refine length of ``reference.csg.refine_length``, about 1 degree, which is the whole facet
agreement tolerance). Every mesh face comes from a flat face of the groove-space solid with normal
``n_g``, and the true surface there is that flat face warped by ``surface.to_world``, whose normal
is ``J^-T n_g`` with ``J = d(to_world)/d(x, y, h)``. So each vertex gets, per flat groove-space
face it belongs to, the exact normal of that face's warped image at the vertex; vertices are
duplicated where faces with different ``n_g`` meet, so a crease (a groove's wall against the base,
its floor against a wall) stays sharp. Mitsuba interpolates these over a face: the remaining error
is second order in the chord.
"""

from __future__ import annotations

import numpy as np

#: Finite-difference step of the Jacobian, groove units: central differences of to_world (an
#: analytic map of coordinates ~1) in double precision are good to ~1e-10 relative at this step.
JACOBIAN_STEP = 1e-6

#: Groove-space face normals equal to this many decimals are one group (one flat face's
#: triangles agree to ~1e-12; a split within a group only duplicates a vertex).
NORMAL_DECIMALS = 6

#: Where the exact normal is undefined (a sphere's poles, where dP/du vanishes) or strays this far
#: from the face's own normal (a degenerate Jacobian), the face normal is kept.
FALLBACK_DEG = 30.0


def surface_jacobian(surface, xyh: np.ndarray, step: float = JACOBIAN_STEP) -> np.ndarray:
    """(N, 3, 3): columns d(to_world)/dx, /dy, /dh at groove-space points ``xyh`` (N, 3), by
    central differences (this includes the ``k h dN`` terms of points off the base surface)."""
    xyh = np.asarray(xyh, dtype=np.float64)
    columns = []
    for axis in range(3):
        offset = np.zeros(3)
        offset[axis] = step
        columns.append((surface.to_world(xyh + offset) - surface.to_world(xyh - offset)) / (2 * step))
    return np.stack(columns, axis=-1)


def warped_normals(jacobian: np.ndarray, n_groove: np.ndarray) -> np.ndarray:
    """(N, 3) unit ``J^-T n_g`` (direction only), written with cross products of J's columns
    ``a, b, c`` (``det(J) J^-T = [b x c, c x a, a x b]``) so a singular J gives a zero vector
    instead of an exception. Zero where undefined."""
    a, b, c = jacobian[..., 0], jacobian[..., 1], jacobian[..., 2]
    det = np.einsum("...i,...i", a, np.cross(b, c))
    n = (n_groove[..., 0:1] * np.cross(b, c) + n_groove[..., 1:2] * np.cross(c, a)
         + n_groove[..., 2:3] * np.cross(a, b)) * np.sign(det)[..., None]
    length = np.linalg.norm(n, axis=-1, keepdims=True)
    return np.where(length > 0, n / np.where(length > 0, length, 1.0), 0.0)


def shading_mesh(surface, world_vertices: np.ndarray, groove_vertices: np.ndarray, faces: np.ndarray):
    """``(vertex_of (V',), faces (M, 3), normals (V', 3))``: the faces re-indexed onto vertices
    duplicated per group of faces with one groove-space normal (``vertex_of``: the original vertex
    of each), each with the exact normal of the warped surface of its group (``J^-T n_g``, unit).
    Same faces, same order, same positions."""
    faces = np.asarray(faces, dtype=np.int64)
    tri_g = groove_vertices[faces]
    n_g = np.cross(tri_g[:, 1] - tri_g[:, 0], tri_g[:, 2] - tri_g[:, 0])
    length = np.linalg.norm(n_g, axis=1, keepdims=True)
    # zero-area faces (the booleans leave a few on crossing patterns) are never hit; they join
    # the base's group rather than making a NaN one
    n_g = np.where(length > 0, n_g / np.where(length > 0, length, 1.0), (0.0, 0.0, 1.0))
    _, group = np.unique(np.round(n_g, NORMAL_DECIMALS), axis=0, return_inverse=True)
    group = group.reshape(-1)
    keys = np.stack([faces.reshape(-1), np.repeat(group, 3)], axis=-1)
    unique_keys, new_index = np.unique(keys, axis=0, return_inverse=True)
    new_faces = new_index.reshape(-1, 3)
    vertex_of, group_of = unique_keys[:, 0], unique_keys[:, 1]
    # One normal per group: the mean of its faces' (equal to 1e-6) unit normals.
    group_normal = np.zeros((group.max() + 1, 3))
    np.add.at(group_normal, group, n_g)
    group_normal /= np.linalg.norm(group_normal, axis=1, keepdims=True)
    normals = warped_normals(surface_jacobian(surface, groove_vertices[vertex_of]), group_normal[group_of])

    # Fallback per (face, corner) to the face's world normal where the exact one is undefined.
    tri_w = world_vertices[faces]
    face_w = np.cross(tri_w[:, 1] - tri_w[:, 0], tri_w[:, 2] - tri_w[:, 0])
    # Faces with no area in world space (a sphere's pole collapses the slab's edge) are never hit.
    length = np.linalg.norm(face_w, axis=1, keepdims=True)
    face_w = np.where(length > 0, face_w / np.where(length > 0, length, 1.0), 0.0)
    corner_normals = normals[new_faces]  # (M, 3, 3)
    cos = np.einsum("mki,mi->mk", corner_normals, face_w)
    bad_corner = cos < np.cos(np.radians(FALLBACK_DEG))
    bad_vertex = np.zeros(len(vertex_of), dtype=bool)
    bad_vertex[new_faces[bad_corner]] = True
    if bad_vertex.any():
        # Faces touching such a vertex get vertices of their own carrying their face normal.
        bad_face = bad_vertex[new_faces].any(axis=1)
        extra = np.arange(3 * bad_face.sum()).reshape(-1, 3) + len(vertex_of)
        vertex_of = np.concatenate([vertex_of, faces[bad_face].reshape(-1)])
        normals = np.concatenate([normals, np.repeat(face_w[bad_face], 3, axis=0)])
        new_faces = new_faces.copy()
        new_faces[bad_face] = extra
    return vertex_of, new_faces, normals
