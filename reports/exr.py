"""OpenEXR I/O (OpenEXR 3.x Python API): float32 channels, ZIP compression, atomic writes.

Channel naming: plain ``"R"``, ``"G"``, ``"B"`` for radiance, ``"layer.X"`` style names for AOVs.
``write_exr`` also accepts an (H, W, 3) array under a layer name, written as ``layer.R``,
``layer.G``, ``layer.B``; under ``"radiance"`` (or ``"RGB"``) it is written as plain R, G, B.
Bool arrays (e.g. ``hit``) are stored as 0/1 floats. NaN and inf are kept as they are.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ._atomic import atomic_path

_PLAIN_RGB_KEYS = ("radiance", "RGB")


def _expand(channels: dict) -> dict[str, np.ndarray]:
    if not isinstance(channels, dict) or not channels:
        raise ValueError("channels: expected a non-empty dict of name -> array")
    out: dict[str, np.ndarray] = {}
    hw = None
    for name, arr in channels.items():
        if not isinstance(name, str) or not name:
            raise ValueError(f"channels: channel names must be non-empty strings, got {name!r}")
        a = np.asarray(arr)
        if a.dtype == np.bool_:
            a = a.astype(np.float32)
        if not (np.issubdtype(a.dtype, np.floating) or np.issubdtype(a.dtype, np.integer)):
            raise ValueError(f"channels[{name!r}]: expected a numeric array, got dtype {a.dtype}")
        if a.ndim == 2:
            parts = {name: a}
        elif a.ndim == 3 and a.shape[2] == 3:
            prefix = "" if name in _PLAIN_RGB_KEYS else f"{name}."
            parts = {f"{prefix}{c}": a[:, :, i] for i, c in enumerate("RGB")}
        elif a.ndim == 3 and a.shape[2] == 1:
            parts = {name: a[:, :, 0]}
        else:
            raise ValueError(f"channels[{name!r}]: expected shape (H, W) or (H, W, 3), got {a.shape}")
        if hw is None:
            hw = a.shape[:2]
            if 0 in hw:
                raise ValueError(f"channels[{name!r}]: image is empty (shape {a.shape})")
        elif a.shape[:2] != hw:
            raise ValueError(f"channels[{name!r}]: size {a.shape[:2]} differs from the first channel's {hw}")
        for k, v in parts.items():
            if k in out:
                raise ValueError(f"channels: channel {k!r} given twice (from {name!r})")
            out[k] = np.ascontiguousarray(v, dtype=np.float32)
    return out


def write_exr(path, channels: dict) -> Path:
    """Write ``channels`` (name -> (H, W) or (H, W, 3) array) to ``path`` as float32 ZIP EXR,
    atomically. Returns the path."""
    import OpenEXR

    chans = _expand(channels)
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    target = Path(path)
    with atomic_path(target, suffix=".exr") as tmp:
        # OpenEXR.File replaces the dict's values with Channel objects: give it our own dict.
        OpenEXR.File(header, dict(chans)).write(str(tmp))
    return target


def read_exr(path) -> dict[str, np.ndarray]:
    """Read every channel of ``path`` as a separate (H, W) array (float32 for float channels)."""
    import OpenEXR

    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"path: no such EXR file: {str(p)!r}")
    try:
        f = OpenEXR.File(str(p), separate_channels=True)
        chans = f.channels()
    except Exception as exc:  # OpenEXR raises RuntimeError-like errors on corrupt files
        raise ValueError(f"path: {str(p)!r} is not a readable EXR file ({exc})") from exc
    return {name: np.array(ch.pixels) for name, ch in chans.items()}
