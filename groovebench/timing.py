"""Frame timing as its own stage, outside the judge's path.

A comparison's accuracy needs no timing: ``groovebench.compare`` judges the images and leaves a
record's timing fields ``NOT_TIMED``. Timing is this module's: ``time_records`` times each
(scene, view, technique) once, at the view's timing size (``timing_size``), under the first
light its records name, and gives the figures to every record of that view and technique (its
lights and modes draw the same program over the same pixels; a light changes uniforms, not the
work), naming the light timed under (``timing_light``). ``measure_frame_times`` is one such
timing, bounded by frames and by wall time (``Settings.timing_wall_s``), so sub-millisecond
frames on a GPU no longer run 16 x ``timing_rounds`` rounds chasing a budget in ms.

On a GPU the harness warms the device up once per context and again only after it sat idle
(``realtime.harness.Harness.time_frames``), not once per call. On a software rasteriser a
frame is CPU work, so the run's other CPU work keeps away from timing through
``groovebench.cpu_lock``, whose scope is one run, never the host.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from groovebench import cpu_lock
from realtime.technique import TIMING_METHODS, PreparedScene
from scenes.model import Camera, Light, Scene

#: Speed is judged on one case per scene (its first view under its first light), timed at this
#: size: at the comparisons' 160x120 a llvmpipe frame is mostly fixed per-frame cost and the
#: overhead ratio varied 0.5-1.6x between processes; at 480x360 fragment work dominates.
SPEED_SIZE = (480, 360)

#: Frames of each program in a timing's first round: the fewest whose median one slow frame
#: cannot move; later rounds take up to ``timing_frames / timing_rounds`` each, as many as fit
#: the wall time left.
FIRST_ROUND_FRAMES = 3
#: The timing method of a software rasteriser (``realtime.harness``: wall clock around
#: ``glFinish``): its frames are CPU work, indicative of no GPU, so a timing there stops after
#: ``Settings.software_timing_wall_s``.
SOFTWARE_TIMING_METHOD = TIMING_METHODS[1]

#: The timing fields of a record no timing stage has filled (``--frames 0``, or a run stopped
#: before its timing): accuracy alone, and it says so.
NOT_TIMED = {"frame_ms": None, "plain_frame_ms": None, "overhead_ratio": None, "timing_method": "not timed",
             "timed_frames": 0, "frame_timing": None, "aov_frame_ms": None, "aov_plain_frame_ms": None,
             "aov_overhead_ratio": None, "timing_light": None}
#: The keys ``time_records`` fills in a record.
TIMING_KEYS = tuple(NOT_TIMED)


def is_speed_case(scene: Scene, view: Camera, light: Light, mode: str = "center") -> bool:
    return mode == "center" and view.name == scene.views[0].name and light.name == scene.lights[0].name


def timing_size(scene: Scene, view: Camera, override: tuple[int, int] | None = None) -> tuple[int, int]:
    """Where frames of ``view`` are timed: ``override`` (``Settings.timing_size``) where given,
    else ``SPEED_SIZE`` for the scene's first view (its speed case), else the view's own size."""
    if override is not None:
        return tuple(override)
    return SPEED_SIZE if view.name == scene.views[0].name else tuple(view.resolution)


def measure_frame_times(prepared: PreparedScene, view: Camera, light: Light, settings,
                        size: tuple[int, int] | None = None) -> dict:
    """Frame times of the technique and the plain technique in interleaved rounds, with no other
    CPU work of this run beside them (``groovebench.cpu_lock``). Each round times the deployed
    programs (``realtime.technique.FRAME_TIMINGS``: one sRGB8 colour target and depth, what a
    renderer ships) and then, with ``settings.aov_timing``, the AOV programs the comparison reads
    back. One round of ``FIRST_ROUND_FRAMES`` at least; then, while the timing has taken less than
    ``settings.timing_wall_s`` of wall time (``software_timing_wall_s`` on a software
    rasteriser), up to ``settings.timing_rounds`` rounds, and more (up to 16x as many) while the
    technique's deployed frames add up to less than ``settings.timing_budget_ms``, each round as
    long as fits the time left: a timing costs about its first round or its wall time, whichever
    is longer, whatever the frame time. ``frame_ms`` and
    ``plain_frame_ms``: medians of all deployed frames, ms; ``overhead_ratio``: fastest deployed
    technique frame over fastest deployed plain frame, since load from elsewhere only ever adds
    time; the ``aov_`` figures the same of the AOV programs (None when not timed)."""
    if size is not None:
        view = replace(view, resolution=tuple(size))
    rounds = max(1, settings.timing_rounds)
    per_round = max(1, -(-settings.timing_frames // rounds))
    timings = ("deployed", "aov") if settings.aov_timing else ("deployed",)
    samples = {(t, key): [] for t in timings for key in ("technique", "plain")}
    method = ""
    wall = settings.timing_wall_s
    frames = min(per_round, FIRST_ROUND_FRAMES)
    with cpu_lock.exclusively():
        start = time.perf_counter()
        i = 0
        while True:
            warmup = settings.timing_warmup if i == 0 else 1
            round_start = time.perf_counter()
            for timing in timings:
                times = prepared.frame_times(view, light, warmup, frames, timing)
                for key in ("technique", "plain"):
                    samples[timing, key] += times[key].samples_ms
                method = times["technique"].method
            i += 1
            now = time.perf_counter()
            if i == 1 and method == SOFTWARE_TIMING_METHOD:
                wall = settings.software_timing_wall_s
            more = i < rounds or (sum(samples["deployed", "technique"]) < settings.timing_budget_ms and i < 16 * rounds)
            if not more or now - start >= wall:
                break
            # the next round fits what is left of the wall time (one frame of every program at
            # least): a round of ``per_round`` frames of 100 ms each would overrun it by seconds
            frame_set_s = (now - round_start) / (frames + warmup)
            frames = max(1, min(per_round, int((wall - (now - start)) / frame_set_s)))
    out = {"frame_timing": "deployed", "timing_method": method, "timed_frames": len(samples["deployed", "technique"])}
    for timing, prefix in (("deployed", ""), ("aov", "aov_")):
        technique, plain = samples.get((timing, "technique")), samples.get((timing, "plain"))
        out.update({f"{prefix}frame_ms": float(np.median(technique)) if technique else None,
                    f"{prefix}plain_frame_ms": float(np.median(plain)) if plain else None,
                    f"{prefix}overhead_ratio": min(technique) / min(plain) if technique else None})
    return out


def time_records(scene: Scene, prepared: dict[str, PreparedScene], records: list[dict], settings,
                 progress=None) -> int:
    """The timing stage of ``scene``'s ``records`` (made by ``prepared``, ``{label:
    PreparedScene}``, keyed by each record's ``technique``): one ``measure_frame_times`` per
    (view, technique), at ``timing_size``, under the first light the view's records name; its
    figures (``TIMING_KEYS``) go into every record of that view and technique. Records with
    ``settings.timing_frames == 0`` stay ``NOT_TIMED``. ``progress(line)`` hears of each timing.
    Returns the number of timings made."""
    if settings.timing_frames == 0:
        return 0
    sized = scene if settings.size is None else scene.with_resolution(*settings.size)
    groups: dict[tuple[str, str], list[dict]] = {}
    for record in records:
        groups.setdefault((record["view"], record["technique"]), []).append(record)
    for n, ((view_name, technique), members) in enumerate(groups.items(), 1):
        view, light = sized.view(view_name), sized.light(members[0]["light"])
        t0 = time.perf_counter()
        size = timing_size(sized, view, settings.timing_size)
        times = measure_frame_times(prepared[technique], view, light, settings, size)
        times["timing_light"] = light.name
        for record in members:
            record.update(times)
        if progress:
            progress(f"timed {scene.name} {view_name} {technique} ({n}/{len(groups)}): {times['frame_ms']:.3f} ms "
                     f"deployed, {times['overhead_ratio']:.2f}x the plain shader, {times['timed_frames']} frames "
                     f"({time.perf_counter() - t0:.1f} s)")
    return len(groups)
