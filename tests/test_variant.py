"""The Mitsuba variant fallback: without LLVM 19 and without a GPU the reference runs on
``scalar_rgb`` (README), ray by ray, and gives the JIT variant's images to float32 rounding."""

import os
import subprocess
import sys

import numpy as np
import pytest

from tests.conftest import CATALOGUE, ROOT

SIZE = (32, 24)

#: Renders every view of v_groove under its first light at SIZE in center mode, in a fresh
#: process (the variant is chosen once per process), into the .npz named by argv[1].
RENDER = f"""
import sys, numpy as np
from scenes.loader import load_scene
from reference.render import render_center
scene = load_scene({str(CATALOGUE / 'v_groove.toml')!r}).with_resolution(*{SIZE!r})
out = {{}}
for view in scene.views:
    frame = render_center(scene, view, scene.lights[0])
    out["variant"] = np.array(frame.info["mitsuba_variant"])
    for key in ("radiance", "hit", "lit", "groove", "position", "normal"):
        out[view.name + "." + key] = getattr(frame, key)
np.savez(sys.argv[1], **out)
"""


def _render(tmp_path, name: str, **env) -> tuple[dict, str]:
    path = tmp_path / f"{name}.npz"
    full = {**os.environ, "PYTHONPATH": str(ROOT), "GROOVEBENCH_CACHE": "off", **env}
    for key in [k for k, v in env.items() if v is None]:
        del full[key]
    proc = subprocess.run([sys.executable, "-c", RENDER, str(path)], cwd=ROOT, env=full,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    with np.load(path) as data:
        return {k: data[k] for k in data.files}, proc.stderr


@pytest.fixture(scope="module")
def jit_frames(tmp_path_factory):
    """The reference as Groovebench picks its variant on this machine (LLVM 19 or CUDA)."""
    frames, _ = _render(tmp_path_factory.mktemp("jit"), "jit")
    if str(frames["variant"]) == "scalar_rgb":
        pytest.fail("this machine has no JIT variant to compare scalar_rgb with: setup.sh installs libllvm19")
    return frames


def _assert_same_images(scalar: dict, jit: dict):
    views = sorted({k.split(".")[0] for k in jit if k != "variant"})
    assert views, "no views rendered"
    for view in views:
        for key in ("hit", "lit", "groove"):
            differ = int(np.sum(scalar[f"{view}.{key}"] != jit[f"{view}.{key}"]))
            assert differ == 0, f"{view}: {key} differs on {differ} pixels"
        ref = jit[f"{view}.radiance"]
        # float32 rounding of the same arithmetic in another order (no fused multiply-adds)
        assert np.max(np.abs(scalar[f"{view}.radiance"] - ref)) <= 1e-5 * ref.max(), view
        hit = jit[f"{view}.hit"]
        assert np.max(np.abs(scalar[f"{view}.position"][hit] - jit[f"{view}.position"][hit])) <= 1e-6, view
        assert np.max(np.abs(scalar[f"{view}.normal"] - jit[f"{view}.normal"])) <= 1e-6, view


def test_forced_scalar_rgb_renders_the_jit_variants_images(tmp_path, jit_frames):
    scalar, _ = _render(tmp_path, "scalar", GROOVEBENCH_VARIANT="scalar_rgb")
    assert str(scalar["variant"]) == "scalar_rgb"
    _assert_same_images(scalar, jit_frames)


def test_fallback_without_llvm_and_gpu_warns_why_and_how_to_fix_and_renders(tmp_path, jit_frames):
    # no LLVM library where drjit looks, no CUDA device: what a machine without either sees
    scalar, err = _render(tmp_path, "fallback", GROOVEBENCH_VARIANT=None, CUDA_VISIBLE_DEVICES="",
                          DRJIT_LIBLLVM_PATH=str(ROOT / "no-such-libLLVM.so"))
    assert str(scalar["variant"]) == "scalar_rgb"
    warning = next((line for line in err.splitlines() if "falls back to scalar_rgb" in line), None)
    assert warning is not None, err[-2000:]
    assert "Why:" in warning and "llvm_ad_rgb failed" in warning
    assert "Fix: apt-get install libllvm19" in warning and "DRJIT_LIBLLVM_PATH" in warning
    _assert_same_images(scalar, jit_frames)


@pytest.mark.parametrize("value", ["llvm_ad_mono", "no_such_variant"])
def test_a_forced_variant_the_reference_cannot_use_is_refused_with_its_reason(value):
    code = ("from reference.variant import select_variant, VariantError\n"
            "from scenes.errors import GroovebenchError\n"
            "try:\n    select_variant()\nexcept VariantError as exc:\n"
            "    assert isinstance(exc, GroovebenchError)\n    print(exc)\n")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120,
                          env={**os.environ, "PYTHONPATH": str(ROOT), "GROOVEBENCH_VARIANT": value})
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert f"GROOVEBENCH_VARIANT={value}: the reference runs on cuda_ad_rgb, llvm_ad_rgb, scalar_rgb only" in proc.stdout
