"""Choosing a Mitsuba variant that really works on this machine.

Mitsuba's ``llvm_ad_rgb`` crashes with LLVM 14/15 ("Cannot select fminimum") and works with
LLVM 19, faster than ``scalar_rgb`` (README.md: ``scalar_rgb`` measured 1-15x slower). drjit loads whatever
libLLVM it finds first, so we point ``DRJIT_LIBLLVM_PATH`` at LLVM 19 before mitsuba is imported.
"""

from __future__ import annotations

import glob
import os
import sys
import warnings

import numpy as np

from scenes.errors import GroovebenchError

#: Where Debian/Ubuntu's ``libllvm19`` puts the library, most specific first.
LLVM19_CANDIDATES = (
    "/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1",
    "/usr/lib/x86_64-linux-gnu/libLLVM-19.so",
    "/usr/lib/llvm-19/lib/libLLVM.so.19.1",
    "/usr/lib/llvm-19/lib/libLLVM-19.so",
)

FORCE_ENV = "GROOVEBENCH_VARIANT"
#: The variants the reference is written for (RGB colours), in the order they are tried.
VARIANTS = ("cuda_ad_rgb", "llvm_ad_rgb", "scalar_rgb")

_chosen: str | None = None


class VariantError(GroovebenchError, RuntimeError):
    """No Mitsuba variant works here, or the one ``GROOVEBENCH_VARIANT`` forces does not."""


def find_llvm19() -> str | None:
    """Path of an LLVM 19 shared library, or None. Never returns LLVM 14/15 (they crash Mitsuba)."""
    candidates = list(LLVM19_CANDIDATES) + sorted(glob.glob("/usr/lib/llvm-19/lib/libLLVM*.so*"))
    return next((p for p in candidates if os.path.isfile(p)), None)


def _works(variant: str) -> str | None:
    """None if ``variant`` runs a tiny computation, else why not."""
    import mitsuba as mi

    if variant not in mi.variants():
        return f"this Mitsuba build has no {variant}"
    try:
        mi.set_variant(variant)
        import drjit as dr

        if variant.startswith("scalar"):
            return None
        # set_variant succeeds even when the JIT backend cannot start: only a kernel proves it.
        x = dr.arange(mi.Float, 8)
        value = float(np.asarray(dr.sum(x * x + 1.0)).ravel()[0])
        if value != 148.0:
            return f"{variant} computed {value} for a sum that is 148"
    except Exception as exc:  # drjit raises RuntimeError or ImportError depending on what is missing
        return f"{variant} failed: {exc}"
    return None


def select_variant() -> str:
    """Set and return the Mitsuba variant: cuda_ad_rgb if it works, else llvm_ad_rgb, else scalar_rgb.

    ``GROOVEBENCH_VARIANT`` forces one (an error if it does not work). Idempotent within a process.
    """
    global _chosen
    if _chosen is not None:
        return _chosen
    llvm_note = ""
    if "DRJIT_LIBLLVM_PATH" not in os.environ:
        path = find_llvm19()
        if path is not None and "mitsuba" not in sys.modules:
            os.environ["DRJIT_LIBLLVM_PATH"] = path
        elif path is None:
            llvm_note = "no LLVM 19 library found (looked at " + ", ".join(LLVM19_CANDIDATES) + ")"
    forced = os.environ.get(FORCE_ENV)
    if forced:
        if forced not in VARIANTS:
            raise VariantError(f"{FORCE_ENV}={forced}: the reference runs on {', '.join(VARIANTS)} only")
        why = _works(forced)
        if why is not None:
            raise VariantError(f"{FORCE_ENV}={forced} does not work here: {why} "
                               f"(unset it to let Groovebench choose; scalar_rgb needs neither LLVM nor a GPU)")
        _chosen = forced
        return forced
    failures = []
    for variant in VARIANTS[:-1]:
        why = _works(variant)
        if why is None:
            _chosen = variant
            return variant
        failures.append(why)
    why = _works("scalar_rgb")
    if why is not None:
        raise VariantError(f"no Mitsuba variant works: {'; '.join(failures + [why])}")
    warnings.warn(
        "Mitsuba falls back to scalar_rgb, which traces the reference ray by ray (up to ~15x slower; "
        "the same images to float32 rounding in center mode, other random samples in area mode). Why: "
        + "; ".join(([llvm_note] if llvm_note else []) + failures)
        + ". Fix: apt-get install libllvm19, or set DRJIT_LIBLLVM_PATH to libLLVM.so.19.1 "
        "(LLVM 14/15 crash Mitsuba's llvm variant, so they are not used).",
        RuntimeWarning,
        stacklevel=2,
    )
    _chosen = "scalar_rgb"
    return _chosen
