"""Where the time goes: the groove shader's deployed frame split into its stages, and the work
each pixel does, counted.

GPU profilers do not see GL fragment shaders here, so the profile is built from the shader itself
(shaders/grooves.frag.glsl). ``TIME_STAGE`` cuts the groove work after a stage and keeps what
the earlier stages computed live; the variants, and the plain shader of the same surface as the
floor, are timed as deployed in one run, interleaved round by round (``rounds``), so their
differences attribute the frame (``PARTS``). ``COUNT_WORK`` writes per-pixel counts of the work
into the AOV targets instead: passes of the eye and light rays over the cell's elements, the
cell's elements, those the eye ray met, spans formed. The counts are of the algorithm, not of
the rasteriser, so llvmpipe's hold on any GPU; the times are the machine's.

Scenes: the cost curves' (``groovebench.studies.costs``: stars of n grooves through one point,
n random scratches) and any scene files. Writes ``time_profile.json``, ``.md`` and ``.html``.
"""

from __future__ import annotations

import html
import platform
import sys
import time
from pathlib import Path

import numpy as np

from groovebench.studies.bench import gpu_name
from realtime.gl import check_errors, create_context, program_binary_size
from realtime.groove_shader import GrooveShader, PreparedGrooves
from realtime.harness import Harness
from realtime.packing import WALK_MARGIN, pack_scene
from realtime.technique import PreparedScene
from reports.plots import study_page
from reports.table import partial_note, write_reports
from scenes.model import Camera, Light, Scene

#: The programs timed, each a stage further than the one before: the plain shader of the same
#: surface (NO_GROOVES: rasterisation, the groove frame, shading), ``TIME_STAGE`` 1, 2 and 3,
#: and the whole shader (``TIME_STAGE`` left out: the deployed program itself).
STAGES = ("plain", "lookup", "first_pass", "eye_ray", "full")

#: The frame's parts: name, (the stage that adds it, the stage before), what it is.
PARTS = (
    ("base", ("plain", None), "the plain shader: rasterisation, the groove frame, shading"),
    ("cell lookup", ("lookup", "plain"), "the grid cell's word"),
    ("eye first pass", ("first_pass", "lookup"), "the eye ray's first pass over the cell (it marks the elements met)"),
    ("eye later passes", ("eye_ray", "first_pass"), "the eye ray's other passes (descent, validation, ties)"),
    ("shadow ray", ("full", "eye_ray"), "the light ray's search"),
)

#: Pixels a GPU shades in lockstep, as rows x columns (a 32-wide warp as 4 x 8 pixels): a warp
#: takes as many passes as its slowest pixel, so ``lockstep`` reports the tiles' maxima too.
WARP_TILE = (4, 8)

#: Per-pixel counters of COUNT_WORK: name -> (AOV image, channel), as grooves.frag.glsl writes them.
COUNTERS = {
    "eye_passes": ("radiance", 0), "light_passes": ("radiance", 1), "cell_elements": ("radiance", 2),
    "elements_met": ("position", 0), "eye_spans": ("position", 1), "light_spans": ("position", 2),
}

#: The counters reported for the grid walk: the first pass's elements visited (the cell's
#: elements, for reach lists) and the passes per ray; ``pixels`` as ``summarise`` gives it.
WALK_COUNTERS = ("pixels", "cell_elements", "eye_passes", "light_passes", "eye_spans", "light_spans")

#: The targets of issue 14 (on a GPU at 1920x1080, deployed): the overhead ratio against the
#: plain shader at most 2 up to 4 grooves per cell and at most 5 at 16 (the stars), 10,000
#: random scratches at 60 FPS or more. scene name -> ("overhead", bound) or ("frame_ms", bound).
TARGETS = {**{f"star_{n}": ("overhead", 2.0) for n in (1, 2, 4)}, "star_16": ("overhead", 5.0),
           "random_10000": ("frame_ms", 1000.0 / 60.0)}


def prepare_stages(scene: Scene, ctx=None) -> dict[str, PreparedScene]:
    """The programs of ``STAGES`` and the counting ones (``"count"``; ``"count_bits"``, which also
    writes the eye ray's met elements as bits: ``met_bits``) over ``scene``, packed once;
    ``"walk"`` and ``"walk_count"``: the deployed and counting programs of ``grooves:lists=walk``
    (paper 3.2's grid walk), timed beside them."""
    technique = GrooveShader(ctx or create_context())
    harness = Harness.for_context(technique.ctx)
    packed = pack_scene(scene)
    walk_packed = pack_scene(scene, list_reach=WALK_MARGIN)

    def variant(defines, lists="reach"):
        return PreparedGrooves(harness, scene, defines, walk_packed if lists == "walk" else packed, lists=lists)

    full = variant({})
    return {"plain": full.plain, "lookup": variant({"TIME_STAGE": 1}), "first_pass": variant({"TIME_STAGE": 2}),
            "eye_ray": variant({"TIME_STAGE": 3}), "full": full, "count": variant({"COUNT_WORK": 1}),
            "count_bits": variant({"COUNT_WORK": 2}),
            "walk": variant({}, "walk"), "walk_count": variant({"COUNT_WORK": 1}, "walk")}


def time_stages(programs: dict[str, PreparedScene], view: Camera, light: Light, frames: int, warmup: int,
                rounds: int) -> dict:
    """Median deployed frame ms of each of ``STAGES`` (and of the walk, where ``programs`` has it)
    over ``rounds`` rounds, each timing every program in turn (``Harness.time_frames``), so load
    from elsewhere falls on all alike."""
    width, height = view.resolution
    harness = programs["full"].harness
    names = STAGES + tuple(name for name in ("walk",) if name in programs)
    draws = {name: (lambda w, h, fbo, p=programs[name]: p.draw(view, light, w, h, fbo)) for name in names}
    stage_ms = harness.median_frame_ms(draws, width, height, warmup, frames, rounds)
    check_errors(harness.ctx, f"timing the stages of '{programs['full'].scene.name}'")
    return {"timing_method": harness.timing_method, "stage_ms": stage_ms}


def parts(stage_ms: dict[str, float]) -> dict[str, float]:
    """ms of each of ``PARTS``: differences of consecutive stages (noise can make one negative)."""
    return {name: stage_ms[stage] - (stage_ms[before] if before else 0.0) for name, (stage, before), _ in PARTS}


def count_work(program: PreparedScene, view: Camera, light: Light) -> dict[str, np.ndarray]:
    """The ``COUNTERS`` of every pixel (float arrays, image shape) and ``hit`` (bool), drawn by
    the counting program of ``prepare_stages``."""
    frame = program.render(view, light)
    images = {"radiance": frame.radiance, "position": frame.position}
    out = {name: images[image][..., channel] for name, (image, channel) in COUNTERS.items()}
    out["hit"] = frame.hit
    return out


def met_bits(program: PreparedScene, view: Camera, light: Light) -> np.ndarray:
    """The elements the eye ray's first pass met, bit k the cell list's k-th, as uint64 (image
    shape), drawn by the bits program of ``prepare_stages`` (``"count_bits"``, COUNT_WORK 2,
    which writes them in its normal target: 22, 22 and 20 bits a channel)."""
    parts = np.rint(program.render(view, light).normal[..., :3]).astype(np.uint64)
    return parts[..., 0] | (parts[..., 1] << np.uint64(22)) | (parts[..., 2] << np.uint64(44))


def popcount(bits: np.ndarray) -> np.ndarray:
    """Set bits of each uint64 (numpy 1.26 has no bitwise_count)."""
    as_bytes = np.ascontiguousarray(bits, dtype=np.uint64).view(np.uint8).reshape(*bits.shape, 8)
    return np.unpackbits(as_bytes, axis=-1).sum(axis=-1)


def span_lockstep(counts: dict[str, np.ndarray], tile: tuple[int, int] = WARP_TILE) -> dict:
    """Elements whose spans the eye ray's first pass forms, per hit pixel (mean), against what a
    SIMD machine running ``tile``-sized tiles in lockstep forms: walking each pixel's list in one
    order, the union over the tile's pixels of the places met (``list_order``: every lane waits
    while any lane forms the k-th element's spans); each pixel taking its own in turn, the most
    any pixel of the tile met (``own_order``). Means over the tiles with a hit pixel."""
    hit = counts["hit"]
    if not hit.any():
        return {"tile": list(tile), "pixel_mean": None, "list_order": None, "own_order": None}
    bits = np.where(hit, counts["met_bits"], np.uint64(0))
    tiles, tile_hit = _tiled(bits, hit, tile)
    union = np.bitwise_or.reduce(np.bitwise_or.reduce(tiles, axis=3), axis=1)
    most = popcount(tiles).max(axis=(1, 3))
    return {"tile": list(tile), "pixel_mean": float(popcount(bits[hit]).mean()),
            "list_order": float(popcount(union)[tile_hit].mean()), "own_order": float(most[tile_hit].mean())}


def summarise(counts: dict[str, np.ndarray], dense: int) -> dict[str, dict]:
    """Each counter's mean, p50, p95 and max over three groups of pixels: every hit pixel, those
    whose cell has an element, and those whose cell has at least ``dense`` (``pixels``: how many)."""
    hit = counts["hit"]
    groups = {"hit": hit, "cells >= 1": hit & (counts["cell_elements"] >= 1),
              f"cells >= {dense}": hit & (counts["cell_elements"] >= dense)}
    out = {}
    for group, mask in groups.items():
        stats = {"pixels": int(mask.sum())}
        for name in COUNTERS:
            values = counts[name][mask]
            stats[name] = None if values.size == 0 else {
                "mean": float(values.mean()), "p50": float(np.percentile(values, 50)),
                "p95": float(np.percentile(values, 95)), "max": float(values.max())}
        out[group] = stats
    return out


def _tiled(values: np.ndarray, hit: np.ndarray, tile: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """``values`` (image shape, 0 where no hit) as (tile rows, rows, tile columns, columns),
    padded to whole tiles with zeros, and per tile whether it holds a hit pixel (padding is none)."""
    rows, cols = tile
    h, w = hit.shape
    ph, pw = -h % rows, -w % cols
    tiles = np.pad(values, ((0, ph), (0, pw))).reshape((h + ph) // rows, rows, (w + pw) // cols, cols)
    tile_hit = np.pad(hit, ((0, ph), (0, pw))).reshape(tiles.shape).any(axis=(1, 3))
    return tiles, tile_hit


def lockstep(counts: dict[str, np.ndarray], tile: tuple[int, int] = WARP_TILE) -> dict:
    """Passes (eye + light ray) per hit pixel, mean, against the mean over ``tile``-sized tiles
    with a hit pixel of the tile's most: what a SIMD machine that runs a tile in lockstep pays.
    ``divergence``: their ratio (1: every pixel of a tile takes as many)."""
    hit = counts["hit"]
    passes = np.where(hit, counts["eye_passes"] + counts["light_passes"], 0.0)
    tiles, tile_hit = _tiled(passes, hit, tile)
    if not hit.any():
        return {"tile": list(tile), "pixel_mean": None, "tile_max_mean": None, "divergence": None}
    pixel_mean = float(passes[hit].mean())
    tile_max_mean = float(tiles.max(axis=(1, 3))[tile_hit].mean())
    return {"tile": list(tile), "pixel_mean": pixel_mean, "tile_max_mean": tile_max_mean,
            "divergence": tile_max_mean / pixel_mean}


def target_of(record: dict) -> dict | None:
    """Issue 14's target for this scene (``TARGETS``), the measured figure and whether it is met."""
    if record["scene"] not in TARGETS:
        return None
    kind, bound = TARGETS[record["scene"]]
    value = record["overhead_ratio"] if kind == "overhead" else record["stage_ms"]["full"]
    return {"kind": kind, "bound": bound, "value": value, "met": value <= bound, "by": value / bound}


def reading(record: dict) -> str:
    """One line: the largest part of the frame and its share, the passes per ray, the target."""
    share = record["parts_share"]
    groove_parts = {k: v for k, v in share.items() if k != "base"}
    top = max(groove_parts, key=groove_parts.get)
    counters = record["counters"]["cells >= 1"] if record["counters"]["cells >= 1"]["pixels"] else record["counters"]["hit"]
    where = "in grooved cells" if record["counters"]["cells >= 1"]["pixels"] else "over the hit pixels"
    line = (f"largest groove part: {top}, {100 * share[top]:.0f} % of the frame (base {100 * share['base']:.0f} %); "
            f"{_mean(counters, 'eye_passes')} passes per eye ray, {_mean(counters, 'light_passes')} per light ray "
            f"{where}")
    if not record["counters"]["cells >= 1"]["pixels"]:
        line += " (no pixel's cell has an element: the groove parts are the cost of code no pixel's branch takes)"
    warp = record["lockstep"]
    if warp["divergence"] is not None:
        line += f"; a {warp['tile'][0]}x{warp['tile'][1]} tile pays {warp['divergence']:.2f}x its pixels' mean passes"
    target = record.get("target")
    if target:
        what = f"overhead {target['value']:.2f}x" if target["kind"] == "overhead" else f"frame {target['value']:.2f} ms"
        bound = f"{target['bound']:g}x" if target["kind"] == "overhead" else f"{target['bound']:.2f} ms (60 FPS)"
        line += (f"; {what} against the target {bound}: " +
                 ("met" if target["met"] else f"missed by {target['by']:.2f}x, {top} the largest groove part"))
    return line


def _mean(stats: dict, name: str) -> str:
    return "-" if stats[name] is None else f"{stats[name]['mean']:.2f}"


def stage_program_bytes(programs: dict[str, PreparedScene]) -> dict[str, int | None]:
    """The size of the driver's binary of each stage's deployed program and the walk's
    (realtime.gl.program_binary_size; None where the driver has none): the code each stage adds, beside
    the time it adds, for a part that costs where no pixel runs it."""
    names = STAGES + tuple(name for name in ("walk",) if name in programs)
    ctx = programs["full"].harness.ctx
    return {name: program_binary_size(ctx, programs[name].programs.deployed.program) for name in names}


def profile_scene(scene: Scene, frames: int, warmup: int, rounds: int, dense: int, ctx=None,
                  prepared: tuple[dict[str, PreparedScene], float] | None = None) -> list[dict]:
    """One record per view of ``scene`` (under its first light): stage times, parts, counters.
    ``prepared``: ``prepare_stages(scene)`` already made, and the seconds it took."""
    if prepared is None:
        start = time.perf_counter()
        prepared = prepare_stages(scene, ctx), time.perf_counter() - start
    programs, prepare_s = prepared
    full, walk = programs["full"], programs["walk"]
    light = scene.lights[0]
    sizes = stage_program_bytes(programs)
    records = []
    for view in scene.views:
        timed = time_stages(programs, view, light, frames, warmup, rounds)
        stage_ms = timed["stage_ms"]
        part_ms = parts(stage_ms)
        counts = count_work(programs["count"], view, light)
        counts["met_bits"] = met_bits(programs["count_bits"], view, light)
        record = {
            "scene": scene.name, "view": view.name, "light": light.name, "grooves": len(scene.grooves),
            "width": view.resolution[0], "height": view.resolution[1],
            "max_cell_elements": full.packed.max_cell_elements, "grid_res": full.packed.grid_res,
            "gl_renderer": full.harness.renderer, "timing_method": timed["timing_method"],
            "frame_timing": "deployed", "frames": frames, "warmup": warmup, "rounds": rounds,
            "stage_ms": stage_ms, "parts_ms": part_ms,
            "parts_share": {k: v / stage_ms["full"] for k, v in part_ms.items()},
            "overhead_ratio": stage_ms["full"] / stage_ms["plain"],
            "dense": dense, "counters": summarise(counts, dense), "lockstep": lockstep(counts),
            "span_lockstep": span_lockstep(counts),
            "prepare_s": prepare_s, "program_bytes": sizes,
            "walk": {
                "frame_ms": stage_ms["walk"], "against_reach": stage_ms["walk"] / stage_ms["full"],
                "memory_kb": walk.packed.memory_kb, "reach_memory_kb": full.packed.memory_kb,
                "max_cell_elements": walk.packed.max_cell_elements,
                # elements visited by the first pass, passes per ray (the walk's mask marks steps,
                # so its elements_met would count steps: left out)
                "counters": {name: stats for name, stats in
                             summarise(count_work(programs["walk_count"], view, light), dense)["hit"].items()
                             if name in WALK_COUNTERS},
            },
        }
        record["target"] = target_of(record)
        record["reading"] = reading(record)
        records.append(record)
    return records


def run_profile(scenes: list[Scene], out: Path, size: tuple[int, int], frames: int, warmup: int, rounds: int,
                dense: int, command: str) -> Path:
    """Profile each of ``scenes`` at ``size``; progress on stderr; returns the Markdown file."""
    ctx = create_context()
    meta = {"command": command, "date": time.strftime("%Y-%m-%d %H:%M %Z"),
            "machine": f"{platform.node()} ({platform.machine()})", "gpu": gpu_name(), "scenes": len(scenes)}

    def write(records: list[dict], done: int) -> None:
        # after every scene (time_profile.partial.* until the last), so a run cut short (a lent
        # GPU's time limit) leaves the scenes it did
        stamped = {**meta, "scenes_done": done}
        write_reports(out, {"time_profile.json": {**stamped, "records": records},
                            "time_profile.md": profile_markdown(records, stamped),
                            "time_profile.html": profile_html(records, stamped)}, done, len(scenes))

    # every scene packed and built before any is timed, so a scene that cannot be packed fails
    # the run before anything is written, and in minutes, not after the others' timing
    prepared = []
    for scene in scenes:
        sized, start = scene.with_resolution(*size), time.perf_counter()
        prepared.append((sized, (prepare_stages(sized, ctx), time.perf_counter() - start)))
        print(f"built {sized.name}'s stage programs", file=sys.stderr, flush=True)
    out.mkdir(parents=True, exist_ok=True)
    records = []
    for i, (scene, programs) in enumerate(prepared, 1):
        start = time.perf_counter()
        new = profile_scene(scene, frames, warmup, rounds, dense, ctx, programs)
        records += new
        for r in new:
            ms = r["stage_ms"]
            print(f"[{i}/{len(scenes)}] {r['scene']} {r['view']}: " +
                  ", ".join(f"{name} {ms[name]:.2f}" for name in STAGES) +
                  f" ms; {r['reading']} ({time.perf_counter() - start:.1f} s)", file=sys.stderr, flush=True)
        write(records, i)
    return out / "time_profile.md"


def profile_markdown(records: list[dict], meta: dict) -> str:
    if not records:
        return "No profile records.\n"
    first = records[0]
    lines = [
        "# Where the time goes", "",
        f"- command: `{meta['command']}`",
        f"- date: {meta['date']}; machine: {meta['machine']}, GPU: {meta['gpu'] or 'none'}",
        *partial_note(meta.get("scenes_done"), meta.get("scenes")),
        f"- GL renderer: {first['gl_renderer']}; timing: {first['timing_method']}, deployed programs (one sRGB8 "
        f"colour target with depth), median of {first['frames']} frames after {first['warmup']} warm-up in "
        f"{first['rounds']} round(s), every stage timed in turn in each round; image {first['width']}x{first['height']}",
        "- stages (shaders/grooves.frag.glsl `TIME_STAGE`): each program does the work of the one before and more; "
        "a part is the difference of two consecutive stages' frame times (noise can make a small one negative):",
        *[f"  - {name}: {what}" for name, _, what in PARTS],
        "- counters (`COUNT_WORK`), per pixel, of the algorithm (the same on any rasteriser): passes of the eye and "
        "light rays over the cell's elements, the elements in the pixel's cell, those the eye ray's first pass met, "
        "spans formed (eye, light); mean / p50 / p95 / max over the pixel group",
        "- targets (issue 14; a GPU at 1920x1080): overhead at most 2x up to 4 grooves per cell (star_1-4), at most "
        "5x at 16 (star_16); 10,000 random scratches at 60 FPS or more. On a software rasteriser they are not the "
        "verdict: the shares and counts are what carries over",
        "",
        "## Frame by stage", "",
        "| scene | view | max/cell | " + " | ".join(f"{n} ms" for n in STAGES) + " | overhead | "
        + " | ".join(f"{n} %" for n, _, _ in PARTS) + " | target |",
        "|---|---|---:|" + "---:|" * (len(STAGES) + 1 + len(PARTS)) + "---|",
    ]
    for r in records:
        target = r["target"]
        verdict = "-" if not target else ("met" if target["met"] else f"missed by {target['by']:.2f}x")
        lines.append(f"| {r['scene']} | {r['view']} | {r['max_cell_elements']} | "
                     + " | ".join(f"{r['stage_ms'][n]:.3f}" for n in STAGES) + f" | {r['overhead_ratio']:.2f} | "
                     + " | ".join(f"{100 * r['parts_share'][n]:.0f}" for n, _, _ in PARTS) + f" | {verdict} |")
    lines += ["", "## Program binaries", "",
              "Bytes of the driver's binary of each stage's deployed program and the walk's (glGetProgramBinary; "
              "'-' where the driver offers none; Mesa's is its intermediate form, not machine code): the code a "
              "stage adds, beside the time it adds.", "",
              "| scene | " + " | ".join(STAGES) + " | walk |", "|---|" + "---:|" * (len(STAGES) + 1)]
    seen = set()
    for r in records:
        if r["scene"] in seen or "program_bytes" not in r:
            continue  # one set of programs per scene, whatever the view
        seen.add(r["scene"])
        lines.append(f"| {r['scene']} | " + " | ".join(
            "-" if r["program_bytes"].get(n) is None else f"{r['program_bytes'][n]:,}" for n in (*STAGES, "walk")) + " |")
    lines += ["", "## Work per pixel", "",
              "| scene | view | pixels | " + " | ".join(COUNTERS) + " |",
              "|---|---|---|" + "---:|" * len(COUNTERS)]
    for r in records:
        for group, stats in r["counters"].items():
            cells = " | ".join("-" if stats[n] is None else
                               f"{stats[n]['mean']:.2f} / {stats[n]['p50']:g} / {stats[n]['p95']:g} / {stats[n]['max']:g}"
                               for n in COUNTERS)
            lines.append(f"| {r['scene']} | {r['view']} | {group}: {stats['pixels']} | {cells} |")
    lines += ["", f"## Lockstep: passes per pixel against per {WARP_TILE[0]}x{WARP_TILE[1]} tile", "",
              "A GPU shades a warp's pixels together, so a tile takes as many passes (eye + light ray) as its "
              "slowest pixel: tile max is the mean over tiles with a hit pixel of that most.", "",
              "| scene | view | passes per hit pixel | tile max | divergence |", "|---|---|---:|---:|---:|"]
    for r in records:
        w = r["lockstep"]
        lines.append(f"| {r['scene']} | {r['view']} | " + (" | ".join(
            ["-"] * 3) if w["divergence"] is None else
            f"{w['pixel_mean']:.2f} | {w['tile_max_mean']:.2f} | {w['divergence']:.2f}") + " |")
    lines += ["", f"## Lockstep: elements whose spans the eye ray's first pass forms, per {WARP_TILE[0]}x"
              f"{WARP_TILE[1]} tile", "",
              "Per hit pixel, the elements its first pass met (their spans formed). A tile in lockstep that walks "
              "each pixel's list in one order forms the spans of the union of the places its pixels met (list "
              "order: every lane waits while any lane forms its k-th element's); one whose pixels each take their "
              "own in turn forms as many as its pixel that met most (own order). Means over tiles with a hit pixel.",
              "", "| scene | view | per hit pixel | tile, list order | tile, own order | list / own |",
              "|---|---|---:|---:|---:|---:|"]
    for r in records:
        w = r.get("span_lockstep")
        if w is None or w["pixel_mean"] is None:
            continue
        ratio = "-" if not w["own_order"] else f"{w['list_order'] / w['own_order']:.2f}"
        lines.append(f"| {r['scene']} | {r['view']} | {w['pixel_mean']:.2f} | {w['list_order']:.2f} | "
                     f"{w['own_order']:.2f} | {ratio} |")
    lines += ["", "## Reach lists against the grid walk (paper 3.2)", "",
              "The kept packing lists in each cell every element within its reach, so one lookup at the base point "
              "gathers what a pixel's rays can meet. The paper's alternative, `grooves:lists=walk`, lists footprints "
              "only and walks the cells along each ray's stretch through the height band, pass by pass (its later "
              "passes visit the steps that met an element). Same images on every valid pixel "
              "(tests/test_grid_walk.py); deployed frames timed in the same rounds. Elements: those the first pass "
              "visits per hit pixel (reach: the cell's list; walk: the cells' along the eye ray), mean; passes per "
              "eye and light ray over the hit pixels, mean.", "",
              "| scene | view | reach ms | walk ms | walk / reach | reach KB | walk KB | max/cell reach | max/cell walk "
              "| elements reach | elements walk | eye passes reach | eye passes walk | light passes reach | light passes walk |",
              "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in records:
        w, c = r["walk"], r["counters"]["hit"]
        lines.append(f"| {r['scene']} | {r['view']} | {r['stage_ms']['full']:.3f} | {w['frame_ms']:.3f} | "
                     f"{w['against_reach']:.2f} | {w['reach_memory_kb']:.1f} | {w['memory_kb']:.1f} | "
                     f"{r['max_cell_elements']} | {w['max_cell_elements']} | "
                     + " | ".join(f"{_mean(c, n)} | {_mean(w['counters'], n)}"
                                  for n in ("cell_elements", "eye_passes", "light_passes")) + " |")
    lines += ["", "## Reading", ""]
    lines += [f"- {r['scene']} ({r['view']}): {r['reading']}" for r in records]
    return "\n".join(lines) + "\n"


#: Fill colours of the parts in the stacked bars, in ``PARTS`` order.
PART_COLOURS = ("#bfbfbf", "#d48806", "#1f6feb", "#722ed1", "#d4380d")


def stacked_bars(records: list[dict], width: int = 640, bar: int = 18) -> str:
    """Inline SVG: one horizontal bar per record, its deployed frame split into ``PARTS`` (share of
    the frame; a negative part is drawn as nothing), with the frame ms at its end."""
    label_w, m = 170, 10
    plot_w = width - label_w - 80
    height = 2 * m + (bar + 6) * len(records) + 24
    parts_svg = [f'<svg width="{width}" height="{height}" xmlns="http://www.w3.org/2000/svg" font-size="11">']
    for i, r in enumerate(records):
        y = m + i * (bar + 6)
        parts_svg.append(f'<text x="{label_w - 6}" y="{y + bar - 5}" text-anchor="end">'
                         f'{html.escape(r["scene"] + " " + r["view"])}</text>')
        x = float(label_w)
        for (name, _, _), colour in zip(PARTS, PART_COLOURS):
            share = max(0.0, r["parts_share"][name])
            w = share * plot_w
            parts_svg.append(f'<rect x="{x:.1f}" y="{y}" width="{w:.1f}" height="{bar}" fill="{colour}">'
                             f'<title>{html.escape(name)}: {r["parts_ms"][name]:.3f} ms ({100 * share:.0f} %)</title></rect>')
            x += w
        parts_svg.append(f'<text x="{x + 4:.1f}" y="{y + bar - 5}">{r["stage_ms"]["full"]:.2f} ms</text>')
    y = height - 14
    x = float(label_w)
    for (name, _, _), colour in zip(PARTS, PART_COLOURS):
        parts_svg.append(f'<rect x="{x:.1f}" y="{y - 9}" width="10" height="10" fill="{colour}"/>'
                         f'<text x="{x + 13:.1f}" y="{y}">{html.escape(name)}</text>')
        x += 14 + 6.5 * len(name) + 10
    parts_svg.append("</svg>")
    return "".join(parts_svg)


def profile_html(records: list[dict], meta: dict) -> str:
    intro = (f"<p>command: <code>{html.escape(meta['command'])}</code>. Each bar is one scene's deployed frame, "
             "split into the shader's stages (share of the frame); hover a part for its ms.</p>")
    return study_page("Where the time goes", intro + (stacked_bars(records) if records else "<p>No records.</p>"),
                      profile_markdown(records, meta))
