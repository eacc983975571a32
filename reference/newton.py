"""The reference's one Newton solver: where a ray meets a warped flat face of a curved surface.

A face of the reference mesh is a flat groove-space triangle ``X0 + a e1 + b e2``; on the true
surface it is ``to_world`` of that (a *warped face*). A ray ``o + t d`` meets it where
``F(a, b, t) = to_world(X0 + a e1 + b e2) - (o + t d) = 0``: three equations in three unknowns,
solved here by Newton's method for both of the reference's uses, its exact visibility
(``reference.exact.ExactVisibility``: from the face's centroid) and the exact position of a chord
hit (``reference.render.trace`` without exact visibility: from the chord hit). One step rule, one
convergence rule and one hit rule, with the settings in ``SETTINGS`` (each with its reason).
"""

from __future__ import annotations

import numpy as np

from reference.normals import surface_jacobian
from scenes.tolerances import Tolerance

SETTINGS: dict[str, Tolerance] = {
    "chord_steps": Tolerance(
        4,
        "steps with the Jacobian taken once, at the start: a warped face is flat to its chord angle "
        "(~1e-2 rad at the refine length of reference.csg.refine_length), so each such step gains "
        "about two digits, at a third of a full step's cost (no Jacobian, one factorisation)",
    ),
    "full_steps": Tolerance(
        2,
        "steps with the Jacobian at the current point after those: quadratic, from the ~1e-8 the "
        "chord steps leave to float64 rounding in one, the second for rays that start farther off",
    ),
    "residual_of_size": Tolerance(
        1e-11,
        "a solution's residual |F| must be at most this times 1 + the size of its coordinates "
        "(metres): float64 rounding of world points is ~1e-16 of their size and the steps take a "
        "converging ray there; 1e-11 leaves five digits for the Jacobian's rounding and rejects "
        "rays that have not converged (a ray that misses the warped face keeps a residual of "
        "its miss distance)",
    ),
    "singular_det": Tolerance(
        1e-300,
        "a step's 3 x 3 system counts as singular (the ray parallel to the face, a pole's "
        "degenerate face) when |det| is at most this: it is not solved, and the ray does not converge",
    ),
    "barycentric": Tolerance(
        1e-9,
        "a solution counts as inside its face within this much of barycentric coordinate, so that "
        "rays through a shared edge find at least one of its faces; 1e-9 of a face of 1e-3 groove "
        "units is 1e-12 groove units, far below any pixel",
    ),
}


def _setting(name: str) -> float:
    return SETTINGS[name].value


def solve(surface, o: np.ndarray, d: np.ndarray, x0: np.ndarray, e1: np.ndarray, e2: np.ndarray,
          ab: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(ab, t, ok)``: rays ``o + t d`` (world, (K, 3)) against the warped faces
    ``surface.to_world(x0 + a e1 + b e2)`` (groove space, (K, 3) each), by Newton's method from
    ``ab`` (K, 2) and ``t`` (K,) (in units of ``d``): ``chord_steps`` steps with the Jacobian of
    the start, then ``full_steps`` with the current one. ``ok`` where every system was regular and
    the final residual is within ``residual_of_size`` (the convergence rule); whether the
    solution is a hit, inside its face and in range, is ``is_hit``'s."""
    k = len(t)
    ab = np.array(ab, dtype=np.float64)
    t = np.array(t, dtype=np.float64)

    def residual(ab, t):
        x = x0 + ab[:, :1] * e1 + ab[:, 1:] * e2
        p = surface.to_world(x)
        return x, p, p - (o + t[:, None] * d)

    def system(x):
        jac = surface_jacobian(surface, x)
        return np.stack([np.einsum("kij,kj->ki", jac, e1), np.einsum("kij,kj->ki", jac, e2), -d], axis=-1)

    chord_steps, full_steps = int(_setting("chord_steps")), int(_setting("full_steps"))
    x, p, f = residual(ab, t)
    m = system(x)
    ok = np.abs(np.linalg.det(m)) > _setting("singular_det")
    for step in range(chord_steps + full_steps):
        if step >= chord_steps:
            m = system(x)
            ok &= np.abs(np.linalg.det(m)) > _setting("singular_det")
        delta = np.zeros((k, 3))
        delta[ok] = np.linalg.solve(m[ok], -f[ok][..., None])[..., 0]
        ab, t = ab + delta[:, :2], t + delta[:, 2]
        x, p, f = residual(ab, t)
    ok &= on_ray(o, p, f)
    return ab, t, ok


def on_ray(o: np.ndarray, p: np.ndarray, f: np.ndarray) -> np.ndarray:
    """(K,) bool, the convergence rule: the point ``p`` (world) of a warped face is on its ray
    from ``o``, its residual ``f = p - (o + t d)`` finite and within ``residual_of_size`` of the
    coordinates' size. ``solve``'s, and the check of ``reference.exact``'s bracketed roots."""
    size = 1.0 + np.maximum(np.linalg.norm(o, axis=1), np.linalg.norm(p, axis=1))
    return np.all(np.isfinite(f), axis=1) & (np.linalg.norm(f, axis=1) <= _setting("residual_of_size") * size)


def is_hit(ab: np.ndarray, t: np.ndarray, ok: np.ndarray, t_max: np.ndarray) -> np.ndarray:
    """(K,) bool, the hit rule: a converged solution (``ok``) inside its face (barycentric
    coordinates ``ab`` within ``barycentric``) with ``0 < t < t_max``."""
    tol = _setting("barycentric")
    return ok & (ab[:, 0] >= -tol) & (ab[:, 1] >= -tol) & (ab.sum(axis=1) <= 1 + tol) & (t > 0) & (t < t_max)


__all__ = ["SETTINGS", "is_hit", "on_ray", "solve"]
