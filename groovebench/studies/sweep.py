"""``groovebench sweep``: the method's own error on a curved surface against groove depth / radius.

The shader linearises the surface around each base point (docs/design.md, the geometry contract); the error that leaves is
the method's, and it must shrink as the grooves get small against the radius. This runs
``groovebench.studies.curved.sweep_depth`` over depth scales and writes ``sweep.json``, ``sweep.md`` and
``sweep.html`` (log-log plots of each error against depth / radius, with the fitted slopes).
"""

from __future__ import annotations

import html
import time
from dataclasses import replace
from pathlib import Path

from groovebench.studies.curved import log_slope, sweep_depth
from reports._atomic import atomic_open
from reports.plots import study_page, svg_plot
from reports.results import write_json
from scenes.model import Scene

#: What is plotted: frame_errors keys, with their captions.
SERIES = (("height_rel_p90", "|h_shader - h_ref| / depth, 90th percentile"),
          ("normal_deg_mean_same_facet", "visible normal, mean angle where both see the same facet (deg)"),
          ("rel_rmse_same_facet", "radiance rel_rmse where both see the same facet"))


def depth_over_radius(scene: Scene) -> float:
    """The scene's groove depth in world units over the surface's radius."""
    return scene.surface.height_scale * (scene.h_max - scene.h_min) / scene.surface.radius


def run_sweep(scene: Scene, out: Path, scales=(1.0, 0.5, 0.25, 0.125), view_name: str | None = None,
              size: tuple[int, int] | None = None, command: str = "", progress=print) -> dict:
    if not hasattr(scene.surface, "radius"):
        raise ValueError(f"{scene.source}: surface.type: a sweep of depth / radius needs a sphere or a cylinder, "
                         f"got {scene.surface.kind!r}")
    view = scene.view(view_name) if view_name else scene.views[0]
    if size is not None:
        view = replace(view, resolution=tuple(size))
    light = scene.lights[0]
    start = time.perf_counter()
    rows = sweep_depth(scene, scales, view=view, light=light)
    ratio = depth_over_radius(scene)
    for row in rows:
        row["depth_over_radius"] = row["s"] * ratio
        progress(f"s = {row['s']:g} (depth / radius {row['depth_over_radius']:.2e}): height p90 "
                 f"{row['height_rel_p90']:.2e} of depth, normal {row['normal_deg_mean_same_facet']:.3f} deg, "
                 f"rel_rmse {row['rel_rmse_same_facet']:.2e} over {row['pixels']} pixels "
                 f"({row['facet_off_pixels']} on another facet)")
    result = {"scene": scene.name, "scene_file": str(scene.source), "view": view.name, "light": light.name,
              "size": "x".join(map(str, view.resolution)),
              "command": command, "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
              "rows": rows, "slopes": {key: log_slope(rows, key) for key, _ in SERIES},
              "elapsed_s": time.perf_counter() - start}
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "sweep.json", result)
    with atomic_open(out / "sweep.md", "w") as fp:
        fp.write(sweep_markdown(result))
    with atomic_open(out / "sweep.html", "w") as fp:
        fp.write(sweep_html(result))
    return result


def sweep_markdown(result: dict) -> str:
    lines = [f"# Method error against depth / radius: {result['scene']} ({result['view']}, {result['light']}, "
             f"{result['size']})", "",
             f"- command: `{result['command']}`", f"- date: {result['date']}", "",
             "| s | depth / radius | pixels | height p90 / depth | normal deg (mean, same facet) | rel_rmse (same facet) | pixels on another facet |",
             "|---:|---:|---:|---:|---:|---:|---:|"]
    for r in result["rows"]:
        lines.append(f"| {r['s']:g} | {r['depth_over_radius']:.3e} | {r['pixels']} | {r['height_rel_p90']:.3e} | "
                     f"{r['normal_deg_mean_same_facet']:.4f} | {r['rel_rmse_same_facet']:.3e} | {r['facet_off_pixels']} |")
    lines += ["", "Log-log slopes against depth (1 = the error relative to depth falls linearly with depth / radius):", ""]
    lines += [f"- {caption}: {result['slopes'][key]:.2f}" for key, caption in SERIES]
    return "\n".join(lines) + "\n"


def sweep_html(result: dict) -> str:
    plots = [svg_plot([(r["depth_over_radius"], r[key]) for r in result["rows"]], "depth / radius",
                      f"{caption} (slope {result['slopes'][key]:.2f})") for key, caption in SERIES]
    intro = (f"<p>{html.escape(result['scene'])}, view {html.escape(result['view'])}, light "
             f"{html.escape(result['light'])}; command: <code>{html.escape(result['command'])}</code>. Log-log axes; "
             "hover a point for its value.</p>")
    return study_page("Groovebench depth sweep", intro + f'<div class="plots">{"".join(plots)}</div>',
                      sweep_markdown(result), heading="Method error against depth / radius")
