"""The representation matrix's outputs, from the matrix dict ``groovebench.studies.matrix``
writes: ``matrix.json``, ``matrix.md`` (a technique x feature table of verdicts, then the
figures), ``matrix.html`` (the same table, cells coloured by verdict, each linking to its
comparison card) and ``sweep.png`` (error against memory of the texel-density sweep).

The matrix dict: ``techniques`` (row order), ``features`` (column order; name, scene, view,
light, reason), ``properties`` (name -> what is judged), ``thresholds`` (represented,
approximated: value and reason), ``cells`` (one per technique x feature: ``technique``,
``feature``, ``verdict``, ``why``, ``properties`` (per property ``agree``, ``judged``, ``changed``
``{agree, judged}``, ``verdict``, ``why``), figures, ``area`` (a filtered technique's area-mode
figures, else None), ``card`` and ``images`` relative to the output folder), ``sweep`` (``points``: technique, label, resolution, memory_kb, rel_rmse, flip,
facet_agreement) or None, ``incomplete`` ('incomplete: N of M cells (interrupted by ...)' for a
run that was stopped, else None), and the run's ``command``, ``date``, ``host``, ``size``,
``gl_renderer``.
"""

from __future__ import annotations

import html as _html
from pathlib import Path

from ._atomic import atomic_open, atomic_path
from .results import write_json

#: Cell colours by verdict (background), as in the page's legend.
COLOURS = {"represented": "#c8e6c9", "approximated": "#fff3b0", "not represented": "#f8c4c4"}
#: A verdict's short form in the Markdown table.
SHORT = {"represented": "yes", "approximated": "approx.", "not represented": "no", "not judged": "n/j"}


def _grid(matrix: dict) -> dict:
    return {(c["technique"], c["feature"]): c for c in matrix["cells"]}


def _pct(v) -> str:
    return "-" if v is None else f"{100 * v:.2f}%"


def _num(v, fmt=".3g") -> str:
    return "-" if v is None else format(v, fmt)


def _property(entry: dict | None) -> str:
    """One property of a cell: ``verdict: agree/judged (changed agree/judged)``; its verdict alone
    where nothing of it is judged."""
    if not entry:
        return "-"
    if not entry["judged"]:
        return SHORT.get(entry["verdict"], entry["verdict"])
    changed = entry["changed"]
    return (f"{SHORT.get(entry['verdict'], entry['verdict'])}: {entry['agree']}/{entry['judged']} "
            f"(changed {changed['agree']}/{changed['judged']})")


def _area(area: dict | None) -> str:
    if not area:
        return "-"
    return (f"rel_rmse {_num(area['rel_rmse'])}, {area['pixels_over_threshold']} of {area['judged_pixels']} over "
            f"the area threshold" + ("" if not area["failures"] else f" ({len(area['failures'])} bound(s) missed)"))


def markdown(matrix: dict) -> str:
    """``matrix.md``: the verdict table (rows techniques, columns features), then every cell's
    figures, the features with their reasons and the thresholds."""
    grid, feats = _grid(matrix), [f["name"] for f in matrix["features"]]
    lines = ["# The representation matrix", "",
             f"- command: `{matrix.get('command') or '-'}`",
             f"- date: {matrix.get('date')}, host: {matrix.get('host')}, image size {matrix.get('size')}",
             f"- GL renderer: {matrix.get('gl_renderer')}",
             *([f"- **{matrix['incomplete']}**"] if matrix.get("incomplete") else []), "",
             "Verdicts: **yes** = represented (within the scene's own bounds), **approx.** = approximated "
             "(outside them, each of " + ", ".join(matrix.get("verdict_properties", [])) + " represented or "
             "approximated: thresholds below), **no** = not represented.", "",
             "| technique | " + " | ".join(feats) + " |", "|---|" + "---|" * len(feats)]
    for t in matrix["techniques"]:
        row = [SHORT.get(grid[(t, f)]["verdict"], "?") if (t, f) in grid else "-" for f in feats]
        lines.append(f"| {t} | " + " | ".join(row) + " |")
    lines += ["", "## Cells", "",
              "| technique | feature | verdict | facets | shadows | rel_rmse | FLIP | frame ms (at) | overhead | KB | why |",
              "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---|"]
    for f in feats:
        for t in matrix["techniques"]:
            c = grid.get((t, f))
            if c is None:
                continue
            lines.append(f"| {t} | {f} | {c['verdict']} | {_pct(c['facet_agreement'])} | {_pct(c['shadow_agreement'])} | "
                         f"{_num(c['rel_rmse'])} | {_num(c['flip'])} | {_num(c['frame_ms'])} ({c.get('timing_size')}) | "
                         f"{_num(c['overhead_ratio'], '.2f')}x | {_num(c['memory_kb'], '.1f')} | {c['why']} |")
    props = list(matrix.get("properties", {}))
    lines += ["", "## Properties", "",
              "Per property: verdict, agreeing pixels / judged pixels, and of the judged pixels whose truth "
              "the grooves change, agreeing / those (each count over its own denominator). **n/j**: not judged.", "",
              "| technique | feature | " + " | ".join(props) + " | area mode (filtered normals) |",
              "|---|---|" + "---|" * (len(props) + 1)]
    for f in feats:
        for t in matrix["techniques"]:
            c = grid.get((t, f))
            if c is not None:
                lines.append(f"| {t} | {f} | " + " | ".join(_property((c.get("properties") or {}).get(k)) for k in props)
                             + f" | {_area(c.get('area'))} |")
    lines += ["", "What each property judges:", ""]
    lines += [f"- {k}: {v}" for k, v in matrix.get("properties", {}).items()]
    lines += ["", "## Features", "", "| feature | scene | view | light | why this case |", "|---|---|---|---|---|"]
    lines += [f"| {f['name']} | {f['scene']} | {f['view']} | {f['light']} | {f['reason']} |" for f in matrix["features"]]
    lines += ["", "## Thresholds of `approximated`", ""]
    lines += [f"- {k}: " + ("" if t["value"] is None else f"{t['value']:g}: ") + t["reason"]
              for k, t in matrix["thresholds"].items()]
    if any(c.get("frame_ms") for c in matrix["cells"]):
        lines += ["", "## Cost against accuracy", "", "![error against frame time, per feature](costs.png)"]
    sweep = matrix.get("sweep")
    if sweep:
        lines += ["", f"## Texel-density sweep ({sweep['feature']})", "", "![error against memory](sweep.png)", "",
                  "| technique | KB | rel_rmse | FLIP | facets |", "|---|---:|---:|---:|---:|"]
        lines += [f"| {p['label']} | {_num(p['memory_kb'], '.1f')} | {_num(p['rel_rmse'])} | {_num(p['flip'])} | "
                  f"{_pct(p['facet_agreement'])} |" for p in sweep["points"]]
    return "\n".join(lines) + "\n"


def _e(v) -> str:
    return _html.escape(str(v))


def page(matrix: dict) -> str:
    """``matrix.html``: the verdict table, cells coloured by verdict and linking to their cards."""
    grid, feats = _grid(matrix), matrix["features"]
    head = "".join(f'<th title="{_e(f["reason"])}">{_e(f["name"])}<br><span class="m">{_e(f["view"])} / '
                   f'{_e(f["light"])}</span></th>' for f in feats)
    rows = []
    for t in matrix["techniques"]:
        cells = []
        for f in feats:
            c = grid.get((t, f["name"]))
            if c is None:
                cells.append("<td>-</td>")
                continue
            thumb = c["images"].get("realtime_png")
            img = f'<img src="{_e(thumb)}" alt="">' if thumb else ""
            cells.append(f'<td style="background:{COLOURS.get(c["verdict"], "#eee")}" title="{_e(c["why"])}">'
                         f'<a href="{_e(c["card"])}">{img}<b>{_e(c["verdict"])}</b></a><br>'
                         + "".join(f'{_e(k)} {_e(_property(v))}<br>' for k, v in (c.get("properties") or {}).items())
                         + (f'area: {_e(_area(c["area"]))}<br>' if c.get("area") else "")
                         + f'rel_rmse {_num(c["rel_rmse"])} &middot; FLIP {_num(c["flip"])}<br>'
                         f'{_num(c["memory_kb"], ".1f")} KB &middot; {_num(c["overhead_ratio"], ".2f")}x plain</td>')
        rows.append(f"<tr><th>{_e(t)}</th>{''.join(cells)}</tr>")
    legend = " ".join(f'<span class="k" style="background:{col}">{_e(v)}</span>' for v, col in COLOURS.items())
    thresholds = "".join(f"<li>{_e(k)}: " + ("" if t["value"] is None else f"{t['value']:g}: ") + f"{_e(t['reason'])}</li>"
                         for k, t in matrix["thresholds"].items())
    sweep = '<h2>Texel-density sweep</h2><img src="sweep.png" alt="error against memory">' if matrix.get("sweep") else ""
    if any(c.get("frame_ms") for c in matrix["cells"]):
        sweep = ('<h2>Cost against accuracy</h2><img src="costs.png" alt="error against frame time, per feature">'
                 + sweep)
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>Groovebench: the representation matrix</title>
<style>
body{{font:14px/1.4 system-ui,sans-serif;margin:1em 1.5em;color:#222}}
table{{border-collapse:collapse}} td,th{{border:1px solid #bbb;padding:.3em .5em;vertical-align:top;font-size:12px}}
td img{{display:block;width:96px;margin-bottom:.2em}} .m{{color:#666;font-weight:normal}}
.k{{padding:.1em .5em;border:1px solid #999}} a{{color:inherit}}
</style></head><body>
<h1>The representation matrix</h1>
<p>command: <code>{_e(matrix.get('command') or '-')}</code><br>{_e(matrix.get('date'))}, {_e(matrix.get('host'))},
image size {_e(matrix.get('size'))}, {_e(matrix.get('gl_renderer'))}</p>
{f"<p><b>{_e(matrix['incomplete'])}</b></p>" if matrix.get("incomplete") else ""}
<p>{legend} &mdash; represented: within the scene's own bounds; approximated: outside them, within the
thresholds below; each cell links to its comparison card (<a href="cases/index.html">all cards</a>).</p>
<table><thead><tr><th>technique</th>{head}</tr></thead><tbody>{''.join(rows)}</tbody></table>
<h2>Thresholds of the verdicts</h2><ul>{thresholds}</ul>
{sweep}
</body></html>
"""


def plot_sweep(sweep: dict, path) -> Path:
    """``sweep.png``: rel_rmse (log) and facet disagreement against memory (KB, log), one line per baked
    technique over its resolutions, one marker per technique without a resolution."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, key, label in ((axes[0], "rel_rmse", "rel_rmse"), (axes[1], "facet_agreement", "1 - facet agreement")):
        names = list(dict.fromkeys(p["technique"] for p in sweep["points"]))
        for name in names:
            pts = [p for p in sweep["points"] if p["technique"] == name and p[key] is not None]
            xs = [p["memory_kb"] for p in pts]
            ys = [(1.0 - p[key]) if key == "facet_agreement" else p[key] for p in pts]
            if any(p["resolution"] is not None for p in pts):
                ax.plot(xs, ys, "o-", label=name)
                for p, x, y in zip(pts, xs, ys):
                    ax.annotate(str(p["resolution"]), (x, y), textcoords="offset points", xytext=(4, 4), fontsize=8)
            else:
                ax.plot(xs, ys, "*", markersize=14, label=f"{name} (its own memory)")
        ax.set_xscale("log")
        if key == "rel_rmse":  # the paper's shader's is some 1e-7: on a linear axis it sits on 0
            ax.set_yscale("log")
        ax.set_xlabel("memory, KB")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"texel-density sweep on {sweep['feature']}: error against memory")
    fig.tight_layout()
    target = Path(path)
    with atomic_path(target, ".png") as tmp:
        fig.savefig(tmp, format="png", dpi=100)
    plt.close(fig)
    return target


def plot_costs(matrix: dict, path) -> Path:
    """``costs.png``: per feature a panel of error (rel_rmse, log) against frame time (ms, log), a
    point per technique and filter variant: what each method's accuracy costs on that feature."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    feats = [f["name"] for f in matrix["features"]]
    cols = min(4, len(feats))
    rows = -(-len(feats) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.4 * cols, 3.0 * rows), squeeze=False)
    markers = dict(zip(matrix["techniques"], "osD^v<>ph*Xx+"))
    for ax, feat in zip(axes.flat, feats):
        for c in matrix["cells"]:
            if c["feature"] == feat and c.get("frame_ms") and c.get("rel_rmse") is not None:
                # rel_rmse 0 (identical images) would sit at minus infinity on the log axis
                ax.plot(c["frame_ms"], max(c["rel_rmse"], 1e-8), markers.get(c["technique"], "o"),
                        label=c["technique"])
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_title(feat, fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[len(feats):]:
        ax.axis("off")
    handles = {}
    for ax in axes.flat:
        for h, label in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(label, h)
    fig.legend(handles.values(), handles.keys(), loc="lower center", ncol=min(5, len(handles)), fontsize=8)
    sizes = sorted({c.get("timing_size") for c in matrix["cells"] if c.get("timing_size")})
    fig.suptitle(f"error (rel_rmse) against deployed frame ms ({', '.join(sizes) or '-'}; "
                 f"{matrix.get('gl_renderer') or '-'})", fontsize=9)
    fig.tight_layout(rect=(0, 0.08, 1, 0.95))
    target = Path(path)
    with atomic_path(target, ".png") as tmp:
        fig.savefig(tmp, format="png", dpi=100)
    plt.close(fig)
    return target


def write_matrix(matrix: dict, out_dir) -> Path:
    """Write ``matrix.json``, ``matrix.md``, ``matrix.html``, ``costs.png`` (error against frame
    time, ``plot_costs``, once a cell was timed) and ``sweep.png`` (when the matrix has a sweep)
    into ``out_dir``, each atomically; returns the page's path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    text, html_page = markdown(matrix), page(matrix)  # before any file: a failure leaves all as they were
    if matrix.get("sweep"):
        plot_sweep(matrix["sweep"], out / "sweep.png")
    if any(c.get("frame_ms") for c in matrix["cells"]):
        plot_costs(matrix, out / "costs.png")
    write_json(out / "matrix.json", matrix)
    with atomic_open(out / "matrix.md") as fp:
        fp.write(text)
    with atomic_open(out / "matrix.html") as fp:
        fp.write(html_page)
    return out / "matrix.html"
