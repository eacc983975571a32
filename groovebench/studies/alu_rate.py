"""ALU rate: how fast this GL device runs arithmetic in a fragment shader, and in a compute shader
where it has one, measured with the same kernel. A frame time says little across devices; the
fragment stage's arithmetic rate says what a fragment-heavy shader can do there, and the ratio to
the compute rate says how much of the device the fragment stage gets (a Hopper part runs pixel
shaders on two of its TPCs only). Writes ``alu_rate.json`` and ``alu_rate.md``.

The kernel is 16 independent chains of multiply-adds (four vec4s, x = a x + b) per pixel, run
``n`` and ``2n`` times; the rate is the FMAs the extra ``n`` add over the time they add, so the
fixed cost of a frame (rasterising, the target's writes, launching) cancels.
"""

from __future__ import annotations

import platform
import statistics
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import moderngl
import numpy as np

from realtime.gl import GLError, check_errors, compute_unavailable, create_context, renderer_string
from realtime.harness import Harness
from reports.table import write_reports

#: Scalar FMAs of one iteration of the kernel's loop: four vec4 chains.
FMAS_PER_ITERATION = 16
#: The chains' constants: |a| < 1 keeps every chain bounded, so no iteration count overflows.
CHAIN_A = (0.9990, 0.9993, 0.9995, 0.9997)
CHAIN_B = (0.0010, 0.0007, 0.0005, 0.0003)
#: Local size of the compute kernel (a common warp-friendly tile).
LOCAL_SIZE = 8
#: Largest difference allowed between a stage's output and the closed form. A float32 loop
#: stays within 5e-5 of it up to 8,192 iterations (2 x the CLI's largest n) with a rounded
#: product and sum, within 5e-7 with fused multiply-adds (tests/test_alu_rate.py: the chains
#: contract, |a| < 1, but unfused rounding settles beside the fixed point); one iteration more or fewer moves
#: every pixel's output by 2e-4 or more up to 512 iterations, so the small counts checked
#: (``CHECK_ITERATIONS``) catch a kernel that skips or folds work, and the timed counts, where
#: the chains have converged further, catch one that computes something else.
KERNEL_TOLERANCE = 1e-4
#: The corner of the image the kernels' outputs are checked on before they are timed, and the
#: loop counts checked besides the timed ones: small counts, where an iteration lost shows.
CHECK_SIZE = (64, 48)
CHECK_ITERATIONS = (1, 7, 64)

_CHAINS = """
uniform int u_iterations;
uniform vec4 u_a;
uniform vec4 u_b;

// Four independent chains a lane (16 FMAs an iteration), seeded from the pixel so that no
// compiler can fold them; their mean is written.
vec4 chains(vec2 pixel) {
    vec4 x = vec4(pixel * 1e-4, 0.25, 0.5);
    vec4 y = x.yzwx, z = x.zwxy, w = x.wxyz;
    for (int i = 0; i < u_iterations; ++i) {
        x = x * u_a + u_b;
        y = y * u_a + u_b;
        z = z * u_a + u_b;
        w = w * u_a + u_b;
    }
    return (x + y + z + w) * 0.25;
}
"""

_VERTEX = """#version 330
void main() {
    // one triangle over the whole target
    vec2 p = vec2((gl_VertexID << 1) & 2, gl_VertexID & 2);
    gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0);
}
"""

_FRAGMENT = "#version 330\n" + _CHAINS + """
out vec4 colour;
void main() { colour = chains(gl_FragCoord.xy - 0.5); }
"""

_COMPUTE = "#version 430\n" + _CHAINS + f"""
layout(local_size_x = {LOCAL_SIZE}, local_size_y = {LOCAL_SIZE}) in;
layout(rgba32f, binding = 0) writeonly uniform image2D u_out;
uniform ivec2 u_size;
void main() {{
    ivec2 p = ivec2(gl_GlobalInvocationID.xy);
    if (p.x < u_size.x && p.y < u_size.y) imageStore(u_out, p, chains(vec2(p)));
}}
"""


def expected_chains(width: int, height: int, iterations: int) -> np.ndarray:
    """The kernel's output, (height, width, 4) float64, from the closed form of x = a x + b:
    x_n = c + (x_0 - c) a^n with c = b / (1 - a); row 0 at the bottom (GL's order)."""
    # the constants as the shader gets them, rounded to float32: their fixed point c is not 1
    a = np.array(CHAIN_A, dtype=np.float32).astype(np.float64)
    b = np.array(CHAIN_B, dtype=np.float32).astype(np.float64)
    c, an = b / (1.0 - a), a ** iterations
    px, py = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    x0 = np.stack([px * 1e-4, py * 1e-4, np.full_like(px, 0.25), np.full_like(px, 0.5)], axis=-1)
    seeds = [x0, x0[..., [1, 2, 3, 0]], x0[..., [2, 3, 0, 1]], x0[..., [3, 0, 1, 2]]]
    return sum(c + (s - c) * an for s in seeds) / 4.0


def rate_from_times(pixels: int, extra_iterations: int, base_ms: float, doubled_ms: float) -> float:
    """FMAs a second: those of ``extra_iterations`` more iterations on every pixel over the time
    they added (``doubled_ms - base_ms``). Raises ValueError when they added none, as the kernel
    was then not what bounded the frames."""
    added_ms = doubled_ms - base_ms
    if added_ms <= 0.0:
        raise ValueError(f"the extra iterations added {added_ms:.4f} ms: no rate")
    return pixels * extra_iterations * FMAS_PER_ITERATION / (added_ms * 1e-3)


@dataclass(frozen=True)
class StageRate:
    """One stage's measurement: ``stage`` "fragment" or "compute"; ``base_ms`` / ``doubled_ms``:
    median frame ms at ``iterations`` and twice as many; ``gfma_s``: 1e9 FMAs a second, None
    where the stage is not offered (``note`` says why)."""
    stage: str
    iterations: int
    base_ms: float | None
    doubled_ms: float | None
    gfma_s: float | None
    max_error: float | None = None   # the output's largest difference from the closed form
    note: str = ""


class AluKernels:
    """The kernel's two programs on ``ctx`` (the compute one only where the context is GL 4.3+),
    each drawn by ``draw(stage, iterations, width, height, fbo)``."""

    def __init__(self, ctx: moderngl.Context):
        self.ctx = ctx
        self.fragment = ctx.program(vertex_shader=_VERTEX, fragment_shader=_FRAGMENT)
        self.vao = ctx.vertex_array(self.fragment, [])
        self.compute = ctx.compute_shader(_COMPUTE) if compute_unavailable(ctx) is None else None
        self._images: dict[tuple[int, int], moderngl.Texture] = {}
        self._float_targets: dict[tuple[int, int], moderngl.Framebuffer] = {}
        for program in (self.fragment, self.compute):
            if program is not None:
                program["u_a"].value = CHAIN_A
                program["u_b"].value = CHAIN_B
        check_errors(ctx, "building the ALU kernels")

    def image(self, width: int, height: int) -> moderngl.Texture:
        key = (width, height)
        if key not in self._images:
            self._images[key] = self.ctx.texture(key, 4, dtype="f4")
        return self._images[key]

    def draw(self, stage: str, iterations: int, width: int, height: int, fbo: moderngl.Framebuffer) -> None:
        if stage == "fragment":
            self.fragment["u_iterations"].value = iterations
            fbo.use()
            self.ctx.viewport = (0, 0, width, height)
            self.vao.render(moderngl.TRIANGLES, vertices=3)
            return
        self.compute["u_iterations"].value = iterations
        self.compute["u_size"].value = (width, height)
        self.image(width, height).bind_to_image(0, read=False, write=True)
        self.compute.run(-(-width // LOCAL_SIZE), -(-height // LOCAL_SIZE))

    def read(self, stage: str, iterations: int, width: int, height: int) -> np.ndarray:
        """The kernel's output at ``iterations``, (height, width, 4) float32, row 0 at the bottom."""
        if stage == "fragment":
            # Kept, not released: releasing a bound framebuffer fails the next one's creation
            # in moderngl (realtime.harness.Harness.framebuffer).
            fbo = self._float_targets.get((width, height))
            if fbo is None:
                fbo = self.ctx.framebuffer(color_attachments=[self.ctx.texture((width, height), 4, dtype="f4")])
                self._float_targets[(width, height)] = fbo
            self.draw(stage, iterations, width, height, fbo)
            data = fbo.read(components=4, dtype="f4")
        else:
            self.draw(stage, iterations, width, height, None)
            self.ctx.memory_barrier()
            data = self.image(width, height).read()
        check_errors(self.ctx, f"reading the {stage} kernel")
        return np.frombuffer(data, dtype=np.float32).reshape(height, width, 4)


def check_kernel(kernels: AluKernels, stage: str, iterations: int) -> float:
    """The stage's output on ``CHECK_SIZE`` against the closed form, at ``CHECK_ITERATIONS`` and the
    timed counts: the largest difference.
    Raises GLError beyond ``KERNEL_TOLERANCE``, as the rate would count FMAs that did not run."""
    width, height = CHECK_SIZE
    worst = 0.0
    for n in sorted({*CHECK_ITERATIONS, iterations, 2 * iterations}):
        error = float(np.max(np.abs(kernels.read(stage, n, width, height) - expected_chains(width, height, n))))
        if not error <= KERNEL_TOLERANCE:
            raise GLError(f"the {stage} ALU kernel at {n} iterations is {error:.3g} off its closed form "
                          f"(at most {KERNEL_TOLERANCE} allowed): it did not run the FMAs its rate counts")
        worst = max(worst, error)
    return worst


def measure(harness: Harness, width: int, height: int, iterations: int, frames: int, warmup: int,
            rounds: int) -> list[StageRate]:
    """Each stage's rate at this size: the kernel at ``iterations`` and twice as many, timed in
    ``rounds`` interleaved rounds (deployed target for the fragment stage), medians compared."""
    ctx = harness.ctx
    kernels = AluKernels(ctx)
    stages = ["fragment"] + (["compute"] if kernels.compute is not None else [])
    errors = {stage: check_kernel(kernels, stage, iterations) for stage in stages}
    draws = {f"{stage}:{n}": (lambda w, h, fbo, stage=stage, n=n: kernels.draw(stage, n, w, h, fbo))
             for stage in stages for n in (iterations, 2 * iterations)}
    medians = harness.median_frame_ms(draws, width, height, warmup, frames, rounds, rotate=True)
    check_errors(ctx, "timing the ALU kernels")
    rates = []
    for stage in stages:
        base, doubled = medians[f"{stage}:{iterations}"], medians[f"{stage}:{2 * iterations}"]
        try:
            gfma, note = rate_from_times(width * height, iterations, base, doubled) / 1e9, ""
        except ValueError as exc:
            gfma, note = None, str(exc)
        rates.append(StageRate(stage, iterations, base, doubled, gfma, errors[stage], note))
    if kernels.compute is None:
        rates.append(StageRate("compute", iterations, None, None, None,
                               note=compute_unavailable(ctx)))
    return rates


def run_alu_rate(out: Path, size: tuple[int, int], iterations: int, frames: int, warmup: int, rounds: int,
                 command: str) -> Path:
    """Measure and write ``alu_rate.json`` and ``alu_rate.md`` into ``out``; the Markdown's path."""
    width, height = size
    ctx = create_context()
    harness = Harness.for_context(ctx)
    started = time.perf_counter()
    rates = measure(harness, width, height, iterations, frames, warmup, rounds)
    by_stage = {r.stage: r for r in rates}
    fragment, compute = by_stage["fragment"], by_stage["compute"]
    ratio = (compute.gfma_s / fragment.gfma_s) if compute.gfma_s and fragment.gfma_s else None
    record = {
        "command": command, "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "machine": f"{platform.node()} ({platform.machine()})", "gl_renderer": renderer_string(ctx),
        "timing_method": harness.timing_method, "width": width, "height": height,
        "frames": frames, "warmup": warmup, "rounds": rounds, "fmas_per_iteration": FMAS_PER_ITERATION,
        "stages": [asdict(r) for r in rates], "compute_over_fragment": ratio,
        "ms_per_kfma_pixel": (width * height * 1e3 / (fragment.gfma_s * 1e9) * 1e3) if fragment.gfma_s else None,
        "elapsed_s": time.perf_counter() - started,
    }
    out.mkdir(parents=True, exist_ok=True)
    write_reports(out, {"alu_rate.json": record, "alu_rate.md": _markdown(record, harness.software)}, 1, 1)
    return out / "alu_rate.md"


def _markdown(record: dict, software: bool) -> str:
    def num(value, fmt):
        return "-" if value is None else format(value, fmt)

    lines = [
        "# ALU rate", "",
        f"- command: `{record['command']}`",
        f"- date: {record['date']}; machine: {record['machine']}",
        f"- GL renderer: {record['gl_renderer']}; timing: {record['timing_method']}, median of "
        f"{record['frames']} frames after {record['warmup']} warm-up in {record['rounds']} interleaved round(s); "
        f"image {record['width']}x{record['height']}",
        f"- kernel: {record['fmas_per_iteration']} independent FMAs an iteration a pixel, run n and 2n times; "
        "rate = the FMAs the extra n add over the time they add (a frame's fixed cost cancels)",
        "",
        "| stage | n | frame ms at n | at 2n | G FMA/s | output off its closed form | note |",
        "|---|---:|---:|---:|---:|---:|---|",
    ]
    for stage in record["stages"]:
        lines.append(f"| {stage['stage']} | {stage['iterations']} | {num(stage['base_ms'], '.3f')} | "
                     f"{num(stage['doubled_ms'], '.3f')} | {num(stage['gfma_s'], '.1f')} | {num(stage['max_error'], '.1e')} | "
                     f"{stage['note']} |")
    lines.append("")
    if record["compute_over_fragment"] is not None:
        lines.append(f"- compute over fragment: **{record['compute_over_fragment']:.1f}x** the fragment stage's "
                     "arithmetic rate, the same kernel on the same device")
    if record["ms_per_kfma_pixel"] is not None:
        lines.append(f"- at the fragment rate, 1,000 FMAs on every pixel of {record['width']}x{record['height']} "
                     f"take **{record['ms_per_kfma_pixel']:.2f} ms** of frame")
    if software:
        lines.append("- a software rasteriser: wall time around glFinish, and both stages run on the same CPU "
                     "cores, so the ratio says nothing of a GPU")
    return "\n".join(lines) + "\n"
