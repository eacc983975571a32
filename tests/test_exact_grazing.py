"""The exact visibility (``reference.exact.ExactVisibility.first_hits``, the whole path: ring,
band, Newton, bracketing) on rays that are nearly, but not quite, grazing: ``|cos|`` to the
face's chord normal in ``[0.1, 0.13]``, at and just above ``reference.exact.GRAZING_COS``, where
Newton from the centroid does not always converge within its steps (tests/test_newton.py). A
pair Newton cannot settle must not be dropped: every ray aimed at a point of a displaced face
must get that hit, at the analytic near root of the displaced sphere or cylinder
(tests/test_newton.py's ``_roots``)."""

from __future__ import annotations

import numpy as np
import pytest

from reference.exact import GRAZING_COS, ExactVisibility
from scenes.csg import GroovedMesh
from tests.test_newton import CYLINDER, SPHERE, _face, _roots

#: Quads per side of the tiny mesh around the aimed-at face (groove space, constant height H).
GRID = 4


def _patch(surface, scale: float) -> tuple[GroovedMesh, int, tuple]:
    """A tiny grooved mesh: a GRID x GRID grid of quads at tests/test_newton.py's height H, the
    quads ``scale`` times ``_face``'s edges, cell (1, 1) split into the aimed-at triangle
    ``(x0, x0 + e1, x0 + e2)`` and its complement; the chords are ``to_world`` of the groove
    vertices, as in the reference's meshes. Returns the mesh, the aimed-at face's index and its
    ``(x0, e1, e2)`` (groove space)."""
    x0, e1, e2 = _face(surface)
    e1, e2 = scale * e1, scale * e2
    i, j = np.meshgrid(np.arange(GRID + 1) - 1.0, np.arange(GRID + 1) - 1.0, indexing="ij")
    groove = x0 + i.reshape(-1, 1) * e1 + j.reshape(-1, 1) * e2

    def at(a, b):  # vertex of grid point (a, b)
        return (a + 1) * (GRID + 1) + (b + 1)

    faces, target = [], None
    for a in range(-1, GRID - 1):
        for b in range(-1, GRID - 1):
            if (a, b) == (0, 0):
                target = len(faces)
            # counter-clockwise seen from outside (+h)
            faces += [[at(a, b), at(a + 1, b), at(a, b + 1)], [at(a + 1, b), at(a + 1, b + 1), at(a, b + 1)]]
    faces = np.array(faces, dtype=np.int64)
    m = len(faces)
    mesh = GroovedMesh(vertices=surface.to_world(groove), groove_vertices=groove, faces=faces,
                       material=np.zeros(m, np.int64), material_names=("base",), groove=np.full(m, -1),
                       kind=np.zeros(m, np.int64), build_s=0.0)
    return mesh, target, (x0, e1, e2)


# Face sizes where Newton from the centroid does not converge on some of these rays (main
# dropped those pairs: 10, 356 and 58 of the 2000 rays lost their hit); the cylinder's face
# does not bend along v, and Newton settles all at test_newton.py's size.
CASES = [(SPHERE, 1.0), (SPHERE, 2.0), (CYLINDER, 3.0)]


@pytest.mark.parametrize("surface, scale", CASES, ids=["sphere-1", "sphere-2", "cylinder-3"])
def test_first_hits_keep_every_hit_just_above_grazing(surface, scale):
    """2000 rays at |cos| 0.1-0.13 to the aimed-at face's chord normal, into random points of it:
    each hits that face at the aimed point, the near root, with the chord hit given and without."""
    mesh, target, (x0, e1, e2) = _patch(surface, scale)
    vis = ExactVisibility(surface, mesh)
    n = 2000
    rng = np.random.default_rng(7)
    # |cos| to the face's chord normal (what GRAZING_COS is compared with) densely in [0.1, 0.13],
    # tilted either way, half along the chord's first edge and half along its second
    cos = np.linspace(GRAZING_COS, 0.13, n)
    ab_true = rng.dirichlet((1, 1, 1), n)[:, :2]
    x = x0 + ab_true[:, :1] * e1 + ab_true[:, 1:] * e2
    aimed = surface.to_world(x)
    chord = mesh.vertices[mesh.faces[target]]
    n_c = vis.chord_normal[target]
    along = np.where((np.arange(n) % 2 == 0)[:, None], chord[1] - chord[0], chord[2] - chord[0])
    along = along - (along @ n_c)[:, None] * n_c
    along /= np.linalg.norm(along, axis=1, keepdims=True)
    sin = np.sqrt(1 - cos**2) * rng.choice([-1, 1], n)
    d = -(cos[:, None] * n_c + sin[:, None] * along)
    o = aimed - 0.05 * d
    # the displaced surface is convex across the ray, so a ray that enters it (d . N < 0) at the
    # aimed point meets it there first: the aimed point is the near root
    normal = surface.frame(x[:, :2] / np.asarray(surface.tiles))[3]
    assert np.all(np.einsum("ki,ki->k", d, normal) < 0)
    near, _ = _roots(surface, o, d)
    np.testing.assert_allclose(o + near[:, None] * d, aimed, atol=1e-12)
    # the case exists: Newton alone leaves some of these rays' pairs with their face unsettled
    unsettled = ~vis.solve(o, d, np.full(n, target))[2]
    assert unsettled.any(), "Newton settles every ray here: the test no longer exercises the bracketing"
    for chord_face in (np.full(n, target), np.full(n, -1)):  # with a chord hit, and the band alone
        hits = vis.first_hits(o, d, chord_face, np.full(n, np.inf))
        missed = ~(np.abs(hits["t"] - near) < 1e-8)
        assert not missed.any(), (
            f"{missed.sum()} of {n} rays lost their hit, at cos {np.round(cos[missed], 4).tolist()[:12]}; "
            f"found t - near {(hits['t'] - near)[missed][:4].tolist()}")
        np.testing.assert_allclose(hits["point"], aimed, atol=1e-9)
        assert np.all(hits["face"] == target)


@pytest.mark.parametrize("surface", [SPHERE, CYLINDER], ids=["sphere", "cylinder"])
def test_a_zero_area_face_gives_no_false_hit(surface):
    """The CSG meshes hold zero-area faces (two groove vertices a rounding apart: fig10_bottom_left
    has some), whose plane is rounding; Newton does not converge on them and bracketing the
    height over that plane finds sign changes that are no meeting. Rays at every angle through
    the patch's interior, one such face added along an inner edge: every ray still hits at the
    analytic near root (the aimed point), none earlier."""
    mesh, target, (x0, e1, e2) = _patch(surface, 1.0)
    a, b = mesh.faces[target, 0], mesh.faces[target, 1]  # the aimed-at face's first edge
    twin = mesh.groove_vertices[b].copy()
    twin[0] = twin[0] + 5 * np.spacing(twin[0])  # a few float steps along the edge, as in the CSG meshes
    groove = np.vstack([mesh.groove_vertices, twin])
    sliver = [a, b, len(groove) - 1]
    faces = np.vstack([mesh.faces, [sliver]])
    m = len(faces)
    mesh = GroovedMesh(vertices=surface.to_world(groove), groove_vertices=groove, faces=faces,
                       material=np.zeros(m, np.int64), material_names=("base",), groove=np.full(m, -1),
                       kind=np.zeros(m, np.int64), build_s=0.0)
    vis = ExactVisibility(surface, mesh)
    rng = np.random.default_rng(11)
    n = 4000
    ab = rng.uniform(-0.8, 1.8, (n, 2))  # within the patch, away from its border
    x = x0 + ab[:, :1] * e1 + ab[:, 1:] * e2
    aimed = surface.to_world(x)
    normal = surface.frame(x[:, :2] / np.asarray(surface.tiles))[3]
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    d = np.where((np.einsum("ki,ki->k", d, normal) < 0)[:, None], d, -d)  # entering at the aimed point
    # below this cosine a ray's entry and exit can fall within one of the bracketing's samples
    # (they are 2 R |cos| apart): tangent rays are not this test's subject
    keep = -np.einsum("ki,ki->k", d, normal) > 0.01
    d, aimed, normal, n = d[keep], aimed[keep], normal[keep], int(keep.sum())
    o = aimed - 0.05 * d
    near, _ = _roots(surface, o, d)
    np.testing.assert_allclose(near, 0.05, atol=1e-12)
    hits = vis.first_hits(o, d, np.full(n, -1), np.full(n, np.inf))
    wrong = ~(np.abs(hits["t"] - near) < 1e-8)
    cos_w = np.round(np.sort(-np.einsum("ki,ki->k", d, normal)[wrong]), 4).tolist()
    assert not wrong.any(), (
        f"{wrong.sum()} of {n} rays hit off the analytic root, cos {cos_w}: faces "
        f"{np.unique(hits['face'][wrong]).tolist()}, t - near {(hits['t'] - near)[wrong][:4].tolist()}")
