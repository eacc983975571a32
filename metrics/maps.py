"""False-colour error maps and 8-bit previews (numpy only, no matplotlib).

Every function returns an (H, W, 3) uint8 sRGB image ready for ``reports.images.write_png``.
"""

from __future__ import annotations

import math

import numpy as np

from ._validate import check_bool_map, check_finite, check_pair

# Anchor colours of viridis and magma (sRGB in [0, 1], at 0, 1/8, ..., 1), linearly
# interpolated to 256 entries. Both tables increase monotonically in lightness.
_VIRIDIS_ANCHORS = np.array([
    (0.267004, 0.004874, 0.329415), (0.282623, 0.140926, 0.457517), (0.229739, 0.322361, 0.545706),
    (0.172719, 0.448791, 0.557885), (0.127568, 0.566949, 0.550556), (0.157851, 0.683765, 0.501686),
    (0.369214, 0.788888, 0.382914), (0.678489, 0.863742, 0.189503), (0.993248, 0.906157, 0.143936),
])
_MAGMA_ANCHORS = np.array([
    (0.001462, 0.000466, 0.013866), (0.078815, 0.054184, 0.211667), (0.232077, 0.059889, 0.437695),
    (0.390384, 0.100379, 0.501864), (0.550287, 0.161158, 0.505719), (0.716387, 0.214982, 0.475290),
    (0.868793, 0.287728, 0.409303), (0.967671, 0.439703, 0.359810), (0.987053, 0.991438, 0.749504),
])


def _table(anchors: np.ndarray, n: int = 256) -> np.ndarray:
    x = np.linspace(0.0, 1.0, len(anchors))
    s = np.linspace(0.0, 1.0, n)
    cols = np.stack([np.interp(s, x, anchors[:, c]) for c in range(3)], axis=-1)
    return np.round(cols * 255.0).astype(np.uint8)


VIRIDIS = _table(_VIRIDIS_ANCHORS)  #: (256, 3) uint8
MAGMA = _table(_MAGMA_ANCHORS)  #: (256, 3) uint8


def _apply(table: np.ndarray, values01: np.ndarray) -> np.ndarray:
    idx = np.clip(np.rint(values01 * (len(table) - 1)), 0, len(table) - 1).astype(np.intp)
    return table[idx]


def _abs_err_gray(test, ref) -> np.ndarray:
    t, r = check_pair(test, ref)
    check_finite("test", t)
    check_finite("ref", r)
    d = np.abs(t - r)
    return d.mean(axis=2) if d.ndim == 3 else d


def error_map_rgb(test, ref, scale=None) -> tuple[np.ndarray, float]:
    """Per-pixel absolute error (mean over channels) in viridis, 0 -> dark purple, ``scale`` -> yellow.

    ``scale`` defaults to the 99th percentile of the error (the maximum if that is 0, 1 if the
    images are identical). Returns ``(rgb uint8 (H, W, 3), scale used)``; record the scale.
    """
    err = _abs_err_gray(test, ref)
    if scale is None:
        s = float(np.percentile(err, 99))
        if s <= 0.0:
            s = float(err.max()) or 1.0
    else:
        try:
            s = float(scale)
        except (TypeError, ValueError):
            raise ValueError(f"scale: expected a positive number, got {scale!r}") from None
        if not (math.isfinite(s) and s > 0.0):
            raise ValueError(f"scale: must be positive and finite, got {scale!r}")
    return _apply(VIRIDIS, err / s), s


def _srgb_encode(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


def preview_srgb(radiance, exposure=1.0) -> np.ndarray:
    """Linear radiance ((H, W, 3) or (H, W)) times ``exposure`` -> clamped sRGB 8-bit (H, W, 3)."""
    a = np.asarray(radiance)
    if a.ndim == 2:
        a = a[:, :, None]
    if a.ndim != 3 or a.shape[2] not in (1, 3) or a.shape[0] == 0 or a.shape[1] == 0:
        raise ValueError(f"radiance: expected shape (H, W, 3) or (H, W), got {np.asarray(radiance).shape}")
    if not (np.issubdtype(a.dtype, np.floating) or np.issubdtype(a.dtype, np.integer)):
        raise ValueError(f"radiance: expected a numeric array, got dtype {a.dtype}")
    try:
        e = float(exposure)
    except (TypeError, ValueError):
        raise ValueError(f"exposure: expected a number, got {exposure!r}") from None
    if not (math.isfinite(e) and e >= 0.0):
        raise ValueError(f"exposure: must be finite and >= 0, got {exposure!r}")
    a = a.astype(np.float64)
    check_finite("radiance", a)
    out = np.round(_srgb_encode(a * e) * 255.0).astype(np.uint8)
    return np.repeat(out, 3, axis=2) if out.shape[2] == 1 else out


def diff_x16(test, ref) -> np.ndarray:
    """|test - ref| per channel, times 16, shown with ``preview_srgb`` (clamped): (H, W, 3) uint8."""
    t, r = check_pair(test, ref)
    check_finite("test", t)
    check_finite("ref", r)
    return preview_srgb(np.abs(t - r) * 16.0)


def magma_rgb(values) -> np.ndarray:
    """Values in [0, 1] ((H, W) or (H, W, 1), e.g. a FLIP map; clipped) -> magma (H, W, 3) uint8."""
    v = np.asarray(values)
    if v.ndim == 3 and v.shape[2] == 1:
        v = v[:, :, 0]
    if v.ndim != 2:
        raise ValueError(f"values: expected shape (H, W), got {np.asarray(values).shape}")
    if not np.issubdtype(v.dtype, np.floating) and not np.issubdtype(v.dtype, np.integer):
        raise ValueError(f"values: expected a numeric array, got dtype {v.dtype}")
    v = v.astype(np.float64)
    check_finite("values", v)
    return _apply(MAGMA, np.clip(v, 0.0, 1.0))


def mismatch_rgb(disagree_map, base_preview, dim=0.35) -> np.ndarray:
    """Disagreeing pixels in pure red over ``base_preview`` ((H, W, 3) uint8) dimmed by ``dim``."""
    b = np.asarray(base_preview)
    if b.dtype != np.uint8 or b.ndim != 3 or b.shape[2] != 3:
        raise ValueError(f"base_preview: expected an (H, W, 3) uint8 image, got shape {b.shape} dtype {b.dtype}")
    d = check_bool_map("disagree_map", disagree_map, b.shape[:2])
    if not (0.0 <= float(dim) <= 1.0):
        raise ValueError(f"dim: must be in [0, 1], got {dim!r}")
    out = np.round(b.astype(np.float64) * float(dim)).astype(np.uint8)
    out[d] = (255, 0, 0)
    return out


#: Colours of the kinds of geometric disagreement, drawn in this order (later ones on top).
MISMATCH_COLOURS = {
    "shadow": (0, 200, 255),
    "height": (255, 0, 255),
    "groove": (255, 220, 0),
    "facet": (255, 0, 0),
}


def mismatch_classes_rgb(maps: dict, base_preview, dim=0.35) -> np.ndarray:
    """Each kind of disagreement (keys of ``MISMATCH_COLOURS``, (H, W) bool maps) in its colour
    over ``base_preview`` dimmed by ``dim``, so an image says *what* disagrees where."""
    unknown = set(maps) - set(MISMATCH_COLOURS)
    if unknown:
        raise ValueError(f"maps: unknown kinds {sorted(unknown)} (known: {list(MISMATCH_COLOURS)})")
    out = mismatch_rgb(np.zeros(np.asarray(base_preview).shape[:2], dtype=bool), base_preview, dim)
    for kind, colour in MISMATCH_COLOURS.items():
        if kind in maps:
            out[check_bool_map(kind, maps[kind], out.shape[:2])] = colour
    return out
