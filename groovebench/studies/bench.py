"""Benchmarks: frame time of the groove shader against a plain shader of the same surface (the
overhead ratio, both measured in one run), reference render time per mode, CSG build time.

Frames are timed as deployed (``frame_ms``, ``plain_frame_ms``, ``overhead_ratio``;
``frame_timing: "deployed"``: one sRGB8 colour target with depth, no AOVs) and as the
comparisons draw them (``aov_frame_ms``, ``aov_plain_frame_ms``, ``aov_overhead_ratio``: three
RGBA32F AOV targets), in ``rounds`` interleaved rounds of both, so load from elsewhere falls on
both alike; each figure is the median of all its rounds' frames.

Numbers go into records (``bench.json``) and a Markdown table (``bench.md``) that names the GL
renderer, the Mitsuba variant and the machine, never into pass/fail tests.
"""

from __future__ import annotations

import platform
import statistics
import subprocess
import time
from pathlib import Path

from groovebench.judge import record_fields
from groovebench.progress import Steps
from groovebench.techniques_pipeline import DEFAULT_TECHNIQUES
from realtime.technique import FRAME_TIMINGS, PreparedScene
from reports.table import partial_note, write_reports
from scenes.model import Scene


def gpu_name() -> str | None:
    """The NVIDIA card's name, or None where there is none (or no nvidia-smi)."""
    try:
        out = subprocess.run(["nvidia-smi", "--query-gpu=name", "--format=csv,noheader"],
                             capture_output=True, text=True, timeout=20)
    except (FileNotFoundError, subprocess.TimeoutExpired):
        return None
    return out.stdout.strip().splitlines()[0] if out.returncode == 0 and out.stdout.strip() else None


def timed_rounds(prepared: PreparedScene, view, light, frames: int, warmup: int, rounds: int) -> dict:
    """Frame times of the deployed and the AOV programs (technique and plain) in ``rounds``
    interleaved rounds of ``frames`` frames each after ``warmup``: the bench's timing fields."""
    samples = {(t, k): [] for t in FRAME_TIMINGS for k in ("technique", "plain")}
    method = ""
    for _ in range(rounds):
        for timing in FRAME_TIMINGS:
            times = prepared.frame_times(view, light, warmup, frames, timing)
            for key in ("technique", "plain"):
                samples[timing, key] += times[key].samples_ms
            method = times["technique"].method
    out = {"frame_timing": "deployed", "timing_method": method, "frames": frames, "warmup": warmup,
           "rounds": rounds}
    for timing, prefix in (("deployed", ""), ("aov", "aov_")):
        technique = statistics.median(samples[timing, "technique"])
        plain = statistics.median(samples[timing, "plain"])
        out.update({f"{prefix}frame_ms": technique, f"{prefix}plain_frame_ms": plain,
                    f"{prefix}overhead_ratio": technique / plain})
    return out


def bench_scene(scene: Scene, prepared: PreparedScene, size: tuple[int, int], spp: int,
                frames: int, warmup: int, with_reference: bool = True, rounds: int = 1) -> list[dict]:
    from reference.render import render_area, render_center
    from reference.csg import grooved_mesh

    scene = scene.with_resolution(*size)
    build_s = grooved_mesh(scene).build_s if with_reference else None
    records = []
    for view in scene.views:
        light = scene.lights[0]
        record = {
            "scene": scene.name, "view": view.name, "light": light.name,
            "width": size[0], "height": size[1],
            **timed_rounds(prepared, view, light, frames, warmup, rounds),
            "gl_renderer": prepared.facts["gl_renderer"],
            **record_fields(prepared.technique_facts),
            "csg_build_s": build_s,
        }
        if with_reference:
            render_center(scene, view, light)  # compiles the kernels: not part of the time
            start = time.perf_counter()
            center = render_center(scene, view, light)
            record["reference_center_s"] = time.perf_counter() - start
            render_area(scene, view, light, spp=spp)
            start = time.perf_counter()
            render_area(scene, view, light, spp=spp)
            record["reference_area_s"] = time.perf_counter() - start
            record["reference_spp"] = spp
            record["mitsuba_variant"] = center.info.get("mitsuba_variant", "")
        records.append(record)
    return records


def bench_markdown(records: list[dict], command: str, done: int | None = None, total: int | None = None) -> str:
    """``bench.md``; ``done`` of ``total`` scenes, where the run has not finished them all."""
    if not records:
        return "No benchmark records.\n"
    first = records[0]
    lines = [
        "# Groovebench benchmark",
        "",
        *partial_note(done, total),
        f"- command: `{command}`",
        f"- date: {time.strftime('%Y-%m-%d %H:%M %Z')}",
        f"- machine: {platform.node()} ({platform.machine()}), GPU: {gpu_name() or 'none'}",
        f"- GL renderer: {first['gl_renderer']}",
        f"- frame timing: {first['timing_method']}, median of {first['frames']} frames after {first['warmup']} "
        f"warm-up, in {first.get('rounds', 1)} interleaved round(s) of both programs",
        "- deployed: the program as a renderer ships it, one 8-bit sRGB colour target (GL_SRGB8_ALPHA8) with "
        "a depth buffer, no AOVs; AOV: the program the comparisons read back, three RGBA32F targets "
        "(radiance, normal, position)",
        f"- Mitsuba variant: {first.get('mitsuba_variant', 'not run')}",
        "",
        "| scene | technique | view | size | frame ms, deployed | plain ms, deployed | overhead, deployed | "
        "frame ms, AOV | plain ms, AOV | overhead, AOV | grid | data | KB | max/cell | CSG s | ref center s | "
        "ref area s (spp) |",
        "|---|---|---|---|---:|---:|---:|---:|---:|---:|---|---|---:|---:|---:|---:|---:|",
    ]
    for r in records:
        def num(key, fmt=""):
            return "-" if r.get(key) is None else format(r[key], fmt)
        lines.append(
            f"| {r['scene']} | {r.get('technique', '-')} | {r['view']} | {r['width']}x{r['height']} | {r['frame_ms']:.3f} | "
            f"{r['plain_frame_ms']:.3f} | {r['overhead_ratio']:.2f} | {num('aov_frame_ms', '.3f')} | "
            f"{num('aov_plain_frame_ms', '.3f')} | {num('aov_overhead_ratio', '.2f')} | {num('grid_res')} | {num('data_res')} | "
            f"{r['memory_kb']:.1f} | {num('max_cell_elements')} | {num('csg_build_s', '.4f')} | "
            f"{num('reference_center_s', '.3f')} | {num('reference_area_s', '.3f')} ({r.get('reference_spp', '-')}) |")
    return "\n".join(lines) + "\n"


def run_bench(scenes: list[Scene], size, spp, frames, warmup, out: Path, command: str, with_reference=True,
              techniques=DEFAULT_TECHNIQUES, rounds: int = 1, progress=None) -> Path:
    """Bench every scene by each of ``techniques``; ``bench.json`` and ``bench.md`` are rewritten
    after every scene, as ``bench.partial.*`` until the last (``reports.table.write_reports``), so a
    run stopped early keeps the scenes it finished. ``progress`` hears of every scene, with an
    estimate of what is left. Returns the path of ``bench.md``."""
    from groovebench.techniques_pipeline import prepare_techniques

    say = progress or (lambda line: None)
    gpu = gpu_name()
    records, clock = [], Steps(len(scenes))
    out.mkdir(parents=True, exist_ok=True)
    for i, scene in enumerate(scenes, 1):
        start = time.perf_counter()
        for prepared in prepare_techniques(scene, techniques).values():
            records += [{**r, "gpu": gpu} for r in bench_scene(scene, prepared, size, spp, frames, warmup,
                                                               with_reference, rounds)]
        write_reports(out, {"bench.json": records, "bench.md": bench_markdown(records, command, i, len(scenes))},
                      i, len(scenes))
        say(f"[{i}/{len(scenes)}] {scene.name}: {time.perf_counter() - start:.1f} s{clock.left(i)}")
    return out / "bench.md"
