"""groovebench alu-rate: the device's arithmetic rate in a fragment and a compute shader, from one
FMA kernel whose output is checked against its closed form (groovebench/studies/alu_rate.py).
The kernels run in the CLI's own process: they need a GL 4.3 context where the suite's is 3.3."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from groovebench.studies.alu_rate import (CHAIN_A, CHAIN_B, CHECK_ITERATIONS, FMAS_PER_ITERATION,
                                          KERNEL_TOLERANCE, expected_chains, rate_from_times)

ROOT = Path(__file__).resolve().parent.parent


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "groovebench", "alu-rate", *args], cwd=ROOT,
                          capture_output=True, text=True, check=False)


def _chains_by_loop(width: int, height: int, iterations: int) -> np.ndarray:
    # the kernel's loop as written in GLSL, in float64 (no rounding to speak of)
    px, py = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    x = np.stack([px * 1e-4, py * 1e-4, np.full_like(px, 0.25), np.full_like(px, 0.5)], axis=-1)
    chains = [x, x[..., [1, 2, 3, 0]], x[..., [2, 3, 0, 1]], x[..., [3, 0, 1, 2]]]
    # the constants as the shader gets them
    a = np.array(CHAIN_A, np.float32).astype(np.float64)
    b = np.array(CHAIN_B, np.float32).astype(np.float64)
    for _ in range(iterations):
        chains = [c * a + b for c in chains]
    return sum(chains) / 4.0


# the counts checked before timing, and those the CLI times by default (256 and 512)
@pytest.mark.parametrize("iterations", sorted({*CHECK_ITERATIONS, 256, 512}))
def test_the_closed_form_is_the_loop_and_one_iteration_shows(iterations):
    closed = expected_chains(9, 5, iterations)
    assert np.max(np.abs(closed - _chains_by_loop(9, 5, iterations))) < 1e-12
    # what the kernel check relies on: an iteration more or fewer moves every pixel by more than
    # the tolerance, up to the counts checked and timed by default
    for other in (iterations - 1, iterations + 1):
        assert np.min(np.abs(closed - expected_chains(9, 5, other))) > 2 * KERNEL_TOLERANCE


def _chains_in_float32(iterations: int, fused: bool) -> np.ndarray:
    # the kernel as a GPU runs it: float32 throughout, each step a rounded product and a rounded
    # sum, or one fused multiply-add (exact in float64 for float32 operands, then rounded)
    px, py = np.meshgrid(np.arange(9, dtype=np.float32), np.arange(5, dtype=np.float32))
    x = np.stack([px * np.float32(1e-4), py * np.float32(1e-4), np.full_like(px, 0.25), np.full_like(px, 0.5)],
                 axis=-1).astype(np.float32)
    chains = [x, x[..., [1, 2, 3, 0]], x[..., [2, 3, 0, 1]], x[..., [3, 0, 1, 2]]]
    a, b = np.array(CHAIN_A, np.float32), np.array(CHAIN_B, np.float32)
    for _ in range(iterations):
        chains = [((c.astype(np.float64) * a + b).astype(np.float32) if fused else (c * a).astype(np.float32) + b)
                  for c in chains]
    return ((chains[0] + chains[1] + chains[2] + chains[3]) * np.float32(0.25)).astype(np.float32)


@pytest.mark.parametrize("fused, bound", [(False, 5e-5), (True, 5e-7)])
def test_a_float32_kernel_stays_within_the_tolerance_up_to_the_largest_count(fused, bound):
    # the CLI takes n up to 4096 and also runs 2n: the check must not fail a correct device there
    for n in (64, 8192):
        error = np.max(np.abs(_chains_in_float32(n, fused) - expected_chains(9, 5, n)))
        assert error <= bound < KERNEL_TOLERANCE, (n, error)


def test_the_rate_is_the_extra_fmas_over_the_time_they_add():
    # 100 pixels, 10 more iterations of 16 FMAs, 1 ms more: 16,000 FMAs in 1e-3 s
    assert rate_from_times(100, 10, 2.0, 3.0) == pytest.approx(100 * 10 * FMAS_PER_ITERATION / 1e-3)
    # a fixed cost cancels: the same added time on a slower base gives the same rate
    assert rate_from_times(100, 10, 7.0, 8.0) == pytest.approx(rate_from_times(100, 10, 2.0, 3.0))
    for base, doubled in ((3.0, 3.0), (3.0, 2.5)):
        with pytest.raises(ValueError, match="no rate"):
            rate_from_times(100, 10, base, doubled)


def test_cli_checks_both_kernels_and_writes_the_report(tmp_path):
    out = tmp_path / "alu"
    done = _cli("--out", str(out), "--size", "64x48", "--iterations", "8", "--frames", "2", "--warmup", "0",
                "--rounds", "1")
    assert done.returncode == 0, done.stderr
    data = json.loads((out / "alu_rate.json").read_text())
    stages = {s["stage"]: s for s in data["stages"]}
    assert set(stages) == {"fragment", "compute"}
    # llvmpipe offers GL 4.5: both kernels ran and matched the closed form at every count checked
    for stage in stages.values():
        assert stage["max_error"] is not None and stage["max_error"] <= KERNEL_TOLERANCE, stage
        assert stage["base_ms"] > 0 and stage["doubled_ms"] > 0
    assert data["width"] == 64 and data["height"] == 48 and data["fmas_per_iteration"] == FMAS_PER_ITERATION
    page = (out / "alu_rate.md").read_text()
    assert "| fragment | 8 |" in page and "| compute | 8 |" in page
    assert not list(out.glob("*.partial.*"))


@pytest.mark.parametrize("option, value, says", [("--iterations", "0", "at least 1"),
                                                 ("--iterations", "4097", "at most 4096"),
                                                 ("--size", "0x48", "--size"),
                                                 ("--rounds", "x", "integer")])
def test_cli_refuses_bad_options_writing_nothing(tmp_path, option, value, says):
    out = tmp_path / "refused"
    done = _cli("--out", str(out), option, value)
    assert done.returncode == 2 and says in done.stderr, done.stderr
    assert not out.exists()


def test_a_context_without_compute_shaders_times_the_fragment_stage_alone():
    # a driver that offers GL 3.3 only, made by lowering the version the kernels read; in a
    # process of its own, as the suite's context is that process's one
    script = """
import json
from groovebench.studies.alu_rate import measure
from realtime.gl import create_context
from realtime.harness import Harness
ctx = create_context()
ctx.version_code = 330
print(json.dumps([r.__dict__ for r in measure(Harness(ctx), 32, 24, 4, 1, 0, 1)]))
"""
    done = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr
    fragment, compute = json.loads(done.stdout.strip().splitlines()[-1])
    assert fragment["stage"] == "fragment" and fragment["max_error"] <= KERNEL_TOLERANCE
    note = compute.pop("note")
    assert compute == {"stage": "compute", "iterations": 4, "base_ms": None, "doubled_ms": None, "gfma_s": None,
                       "max_error": None}
    assert note.startswith("compute shaders need OpenGL 4.3; this context is OpenGL 3.3 (llvmpipe"), note
