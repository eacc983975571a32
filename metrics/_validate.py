"""Shared argument checks for the metric functions (internal)."""

from __future__ import annotations

import numpy as np


def as_float_image(name: str, a, *, channels_ok=(2, 3)) -> np.ndarray:
    """Return ``a`` as a float64 array of 2 or 3 dimensions, or raise ValueError naming ``name``."""
    if a is None:
        raise ValueError(f"{name}: expected an array, got None")
    arr = np.asarray(a)
    if arr.dtype == object or not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)
                                   or arr.dtype == np.bool_):
        raise ValueError(f"{name}: expected a numeric array, got dtype {arr.dtype}")
    if arr.ndim not in channels_ok:
        raise ValueError(f"{name}: expected an (H, W) or (H, W, C) array, got shape {arr.shape}")
    if arr.shape[0] == 0 or arr.shape[1] == 0:
        raise ValueError(f"{name}: image is empty (shape {arr.shape})")
    return arr.astype(np.float64, copy=False)


def check_pair(test, ref) -> tuple[np.ndarray, np.ndarray]:
    t = as_float_image("test", test)
    r = as_float_image("ref", ref)
    if t.shape != r.shape:
        raise ValueError(f"test and ref must have the same shape, got test {t.shape} and ref {r.shape}")
    return t, r


def check_mask(mask, hw: tuple[int, int], name: str = "mask") -> np.ndarray:
    """Return a (H, W) bool mask (all True when ``mask`` is None); raise if it selects nothing."""
    if mask is None:
        return np.ones(hw, dtype=bool)
    m = np.asarray(mask)
    if m.dtype != np.bool_:
        raise ValueError(f"{name}: expected a bool array, got dtype {m.dtype}")
    if m.shape != tuple(hw):
        raise ValueError(f"{name}: expected shape {tuple(hw)} (H, W) of the images, got {m.shape}")
    if not m.any():
        raise ValueError(f"{name}: selects no pixels")
    return m


def check_finite(name: str, values: np.ndarray) -> None:
    bad = ~np.isfinite(values)
    if bad.any():
        raise ValueError(f"{name}: contains {int(bad.sum())} non-finite value(s) (NaN or inf) in the evaluated pixels")


def check_bool_map(name: str, a, hw: tuple[int, int] | None = None) -> np.ndarray:
    if a is None:
        raise ValueError(f"{name}: expected a bool (H, W) array, got None")
    m = np.asarray(a)
    if m.dtype != np.bool_:
        raise ValueError(f"{name}: expected a bool array, got dtype {m.dtype}")
    if m.ndim != 2:
        raise ValueError(f"{name}: expected shape (H, W), got {m.shape}")
    if hw is not None and m.shape != tuple(hw):
        raise ValueError(f"{name}: expected shape {tuple(hw)}, got {m.shape}")
    return m
