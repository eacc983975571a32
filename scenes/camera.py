"""The pinhole camera convention shared by both renderers, and per-pixel base-surface facts.

Images are row-major with row 0 at the top. Both renderers must place their samples exactly as
``sample_offsets`` says; the tests check that Mitsuba's own sensor and the GL rasteriser agree.
"""

from __future__ import annotations

import math

import numpy as np

from scenes.model import Camera, Light, PointLight, angle_between


def camera_frame(cam: Camera) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(forward, right, up)``: orthonormal, right-handed with ``right = forward x up``."""
    forward = np.subtract(cam.target, cam.position).astype(np.float64)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, cam.up)
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    return forward, right, up


def sample_offsets(mode: str, k: int = 1) -> np.ndarray:
    """Sample positions inside a pixel, shape (k*k, 2), in [0, 1)^2 (x right, y down).

    ``center``: the pixel centre; ``area``: a regular k x k grid (the centres of k x k subpixels).
    """
    if mode == "center":
        return np.array([[0.5, 0.5]])
    s = (np.arange(k) + 0.5) / k
    xs, ys = np.meshgrid(s, s)
    return np.stack([xs.ravel(), ys.ravel()], axis=-1)


def pixel_rays(cam: Camera, offset: tuple[float, float] = (0.5, 0.5)) -> tuple[np.ndarray, np.ndarray]:
    """``(origin (3,), directions (H, W, 3))``: unit ray directions through each pixel's sample."""
    width, height = cam.resolution
    forward, right, up = camera_frame(cam)
    tan_half = math.tan(math.radians(cam.fov_deg) / 2)
    j = np.arange(width) + offset[0]
    i = np.arange(height) + offset[1]
    x = (2 * j / width - 1) * tan_half * width / height
    y = (1 - 2 * i / height) * tan_half
    dirs = forward + x[None, :, None] * right + y[:, None, None] * up
    dirs /= np.linalg.norm(dirs, axis=-1, keepdims=True)
    return np.asarray(cam.position, dtype=np.float64), dirs


def base_points(surface, cam: Camera, offset=(0.5, 0.5)) -> tuple[np.ndarray, np.ndarray]:
    """``(uv (H, W, 2), hit (H, W))``: where each pixel's ray meets the base surface ``h = 0``, in
    surface coordinates."""
    origin, dirs = pixel_rays(cam, offset)
    return surface.intersect(origin, dirs)


def interior_mask(surface, cam: Camera, margin: float, base=None) -> np.ndarray:
    """Pixels whose base point lies at least ``margin`` (groove units: uv times the tiles, the
    units of a groove's reach) inside the surface's edges. ``base``: the view's ``base_points``,
    when the caller has them already (on a mesh each is a ray cast against every triangle).

    Near a plane's edges the reference slab's side walls and the finite plane's end change the
    image in ways that are not part of either method; a sphere's poles (where ``dP/du`` vanishes)
    and a cylinder's open ends likewise, and a mesh's chart boundary. Comparisons leave those
    pixels out.
    """
    uv, hit = base if base is not None else base_points(surface, cam)
    if surface.kind == "mesh":
        # the chart's boundary is where the reference's crop walls stand (on a chart of the
        # whole unit square: the same pixels as a plane's test below)
        return hit & (surface.boundary_distance(uv) >= margin)
    # the margin is a reach, in groove units: a tile of uv holds 1 / tiles of it
    per_axis = margin / np.asarray(surface.tiles, dtype=np.float64)
    if surface.kind == "plane":
        return hit & np.all((uv >= per_axis) & (uv <= 1 - per_axis), axis=-1)
    return hit & (uv[..., 1] >= per_axis[1]) & (uv[..., 1] <= 1 - per_axis[1])


def base_angles(surface, cam: Camera, light: Light, base=None) -> tuple[np.ndarray, np.ndarray]:
    """``(view_deg, light_deg)`` per pixel: angles from the base normal at each base point
    (``base``: the view's ``base_points`` if already cast, as for ``interior_mask``)."""
    uv, _ = base if base is not None else base_points(surface, cam)
    points, _, _, n = surface.frame(uv)
    to_eye = np.asarray(cam.position) - points
    if isinstance(light, PointLight):
        to_light = np.asarray(light.position) - points
    else:
        to_light = np.broadcast_to(-np.asarray(light.direction, dtype=np.float64), points.shape)
    return angle_between(to_eye, n), angle_between(to_light, n)
