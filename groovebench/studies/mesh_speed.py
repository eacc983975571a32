"""The paper's speed claim, measured: its groove shader (``grooves``, both passes: the fragment
pass and ``pass=compute``) against the true geometry rasterised (``mesh``: the exact CSG mesh with
a shadow map, realtime/raster_mesh.py), its peers (normal mapping, POM, relief mapping) and the
plain base surface, on scenes of 10, 100, 1,000 and 10,000 random straight scratches
(``groovebench.studies.costs.random_scene``), in one run at one image size.

Per scene and technique: frame time through the harness as every comparison times it
(``groovebench.timing.measure_frame_times``: the technique and the plain technique on the same
surface in interleaved rounds of one run, holding the machine's timing lock; median frame times,
and the overhead ratio as fastest over fastest frame; the mesh's frame includes its shadow-map
pass), GPU memory by each technique's rule
(``TechniqueFacts``), and the preparation time; for the mesh the CSG build apart (not in any frame
time), with its triangle and vertex counts. Writes ``mesh_speed.json``, ``mesh_speed.md`` and
``mesh_speed.html`` (log-log SVG plots) under the output folder after every scene, and
``mesh_speed.png`` (frame ms against scratches, every technique, log-log; matplotlib) at the end.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from groovebench.compare import Settings
from groovebench.judge import record_fields
from groovebench.progress import interrupted_by
from groovebench.timing import measure_frame_times
from groovebench.studies.costs import TOTALS, random_scene
from realtime.techniques import TechniqueSpec, create, parse_spec
from reports.plots import study_page, svg_plot
from scenes.model import Scene

#: What is timed, as ``--technique`` names it (the labels in the rows: ``grooves[pass=compute]``).
SPECS = tuple(parse_spec(text) for text in (
    "grooves", "grooves:pass=compute", "mesh", "normal_map", "pom", "relief", "plain"))
TECHNIQUES = tuple(spec.label for spec in SPECS)


def measure(scene: Scene, spec: TechniqueSpec, params: dict, frames: int, warmup: int) -> dict:
    """One technique on one scene: prepare (timed), then frame times against plain."""
    start = time.perf_counter()
    prepared = create(spec.name, **spec.kwargs, **params).prepare(scene)
    prepare_s = time.perf_counter() - start
    view, light = scene.views[0], scene.lights[0]
    times = measure_frame_times(prepared, view, light, Settings(timing_frames=frames, timing_warmup=warmup))
    facts = prepared.technique_facts
    csg_s = facts.extras.get("csg_build_s")
    return {
        "scene": scene.name, "grooves": len(scene.grooves),
        "width": view.resolution[0], "height": view.resolution[1], "warmup": warmup,
        **times, "gl_renderer": facts.gl_renderer,
        **record_fields(facts), "technique": spec.label,
        # preparation less the CSG build: packing and compiling, or uploading the mesh
        "prepare_s": prepare_s - (csg_s or 0.0), "csg_build_s": csg_s,
        "triangles": facts.extras.get("triangles"), "vertices": facts.extras.get("vertices"),
        "shadow_map": facts.extras.get("shadow_map"), "note": "",
    }


def run_mesh_speed(out: Path, frames: int, warmup: int, size, shadow_map: int, csg_budget_s: float,
                   totals=TOTALS, command: str = "", progress=None) -> Path:
    """Every scene of ``totals`` grooves for each of ``TECHNIQUES``. Once a CSG build takes more
    than a tenth of ``csg_budget_s`` seconds, larger scenes' meshes are not built (the next
    scene has 10x the grooves, and its build grows faster than that): their ``mesh`` row says so."""
    say = progress or (lambda line: print(line, file=sys.stderr, flush=True))
    rows = []
    skip_mesh = False
    result = {"command": command, "size": list(size), "shadow_map": shadow_map, "csg_budget_s": csg_budget_s,
              "rows": rows, "incomplete": None}
    total = len(totals) * len(TECHNIQUES)
    try:
        for n in totals:
            scene = random_scene(n, 0, size)
            for spec in SPECS:
                name = spec.label
                if name == "mesh" and skip_mesh:
                    rows.append({"scene": scene.name, "grooves": n, "technique": name, "note":
                                 f"not run: a smaller scene's CSG build took over a tenth of the {csg_budget_s:g} s budget"})
                    say(f"{scene.name} mesh: skipped (CSG budget)")
                    continue
                t0 = time.perf_counter()
                row = measure(scene, spec, {"shadow_map": shadow_map} if name == "mesh" else {}, frames, warmup)
                rows.append(row)
                if row["csg_build_s"] is not None and row["csg_build_s"] > csg_budget_s / 10:
                    skip_mesh = True
                csg = f", CSG {row['csg_build_s']:.2f} s, {row['triangles']} triangles" if row["csg_build_s"] is not None else ""
                say(f"{scene.name} {name}: frame {row['frame_ms']:.2f} ms (plain {row['plain_frame_ms']:.2f}), "
                    f"{row['memory_kb']:.0f} KB{csg} ({time.perf_counter() - t0:.1f} s)")
                # written after every measurement: a run stopped in a long bake or CSG build keeps
                # what it measured
                _write(out, result)
    except KeyboardInterrupt as exc:
        result["incomplete"] = f"incomplete: {len(rows)} of {total} measurements (interrupted by {interrupted_by(exc)})"
        _write(out, result)
        write_plot(result, out / "mesh_speed.png")
        raise
    write_plot(result, out / "mesh_speed.png")
    return out / "mesh_speed.md"


def write_plot(result: dict, path: Path) -> None:
    """Frame ms against scratches, log-log, one line per technique (matplotlib)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from reports._atomic import atomic_open

    rows = [r for r in result["rows"] if "frame_ms" in r]
    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=120)
    for name in TECHNIQUES:
        points = sorted((r["grooves"], r["frame_ms"]) for r in rows if r["technique"] == name)
        if points:
            ax.plot(*zip(*points), marker="o", label=name)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("random scratches")
    ax.set_ylabel("frame ms (median)")
    first = rows[0] if rows else {}
    ax.set_title(f"{result['size'][0]}x{result['size'][1]}, {first.get('gl_renderer', '-')}", fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    with atomic_open(path, "wb") as f:
        fig.savefig(f, format="png")
    plt.close(fig)


def _write(out: Path, result: dict) -> None:
    from reports._atomic import atomic_open
    from reports.results import write_json

    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "mesh_speed.json", result)
    with atomic_open(out / "mesh_speed.md") as f:
        f.write(mesh_speed_markdown(result))
    with atomic_open(out / "mesh_speed.html") as f:
        f.write(mesh_speed_html(result))


def _fmt(value, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def mesh_speed_markdown(result: dict) -> str:
    measured = [r for r in result["rows"] if "frame_ms" in r]
    first = measured[0] if measured else {}
    lines = ["# The paper's speed claim: groove shader vs rasterised true mesh vs plain", "",
             f"- command: `{result['command']}`",
             *([f"- **{result['incomplete']}**"] if result.get("incomplete") else []),
             f"- GL renderer: {first.get('gl_renderer', '-')}; timing: {first.get('timing_method', '-')}",
             f"- image {result['size'][0]}x{result['size'][1]}; mesh shadow map {result['shadow_map']}^2 texels; "
             "frame time: median, each technique timed against the plain one in interleaved rounds of one run "
             "(overhead: fastest frame over fastest plain frame)",
             "- memory by each technique's rule (grooves: Table 1's grid cells x 4 B + data texels x 16 B; mesh: "
             "vertex + index buffers + per-face texels x 16 B + shadow map texels x 4 B; plain: material texels)",
             "- CSG build: the mesh's construction (scenes/csg.py), once per scene, in no frame time", "",
             "| grooves | technique | frame ms | plain ms | overhead | memory KB | prepare s | CSG build s | "
             "triangles | note |",
             "|---:|---|---:|---:|---:|---:|---:|---:|---:|---|"]
    for r in result["rows"]:
        lines.append(f"| {r['grooves']} | {r['technique']} | {_fmt(r.get('frame_ms'), '.3f')} | "
                     f"{_fmt(r.get('plain_frame_ms'), '.3f')} | {_fmt(r.get('overhead_ratio'), '.2f')} | "
                     f"{_fmt(r.get('memory_kb'), '.1f')} | {_fmt(r.get('prepare_s'), '.3f')} | "
                     f"{_fmt(r.get('csg_build_s'), '.3f')} | {_fmt(r.get('triangles'), 'd')} | {r['note']} |")
    return "\n".join(lines) + "\n"


def mesh_speed_html(result: dict) -> str:
    rows = [r for r in result["rows"] if "frame_ms" in r]

    def curves(key):
        return {name: [(r["grooves"], r[key]) for r in rows if r["technique"] == name] for name in TECHNIQUES}

    plots = [svg_plot(curves("frame_ms"), "grooves", "frame ms"),
             svg_plot(curves("overhead_ratio"), "grooves", "frame / plain frame"),
             svg_plot(curves("memory_kb"), "grooves", "memory KB"),
             svg_plot([(r["grooves"], r["csg_build_s"]) for r in rows if r["technique"] == "mesh"], "grooves",
                      "CSG build s")]
    return study_page("Groovebench: mesh speed", f"<div class='plots'>{''.join(plots)}</div>",
                      mesh_speed_markdown(result), heading="Groove shader vs rasterised true mesh vs plain")
