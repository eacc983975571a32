"""The distribution report of a corpus run: per technique, the spread of each figure over the
corpus (histograms; percentiles p1, p5, p50, p95, p99), the worst scenes linked to their cards in
``index.html`` (``reports.html``: card ``#rec-I`` is record ``I`` of ``results.json``), and the
figures against scene parameters (groove density, view angle) as plots. Reads records only: the
``corpus`` part of each record holds the scene parameters (``groovebench.studies.corpus``).

For an agreement (facet, shadow: the fraction of judged pixels that see the same) the bad tail
is the low percentiles, p1 and p5; for an error (rel_rmse, FLIP) the high ones, p95 and p99.
"""

from __future__ import annotations

import html
from pathlib import Path

import numpy as np

from reports._atomic import atomic_open, atomic_path

#: (record key, label, whether higher is better, log scale)
FIGURES = (("facet_agreement", "facet agreement", True, False),
           ("shadow_agreement", "shadow agreement", True, False),
           ("groove_agreement", "groove agreement", True, False),
           ("rel_rmse", "rel_rmse", False, True),
           ("flip", "FLIP (mean)", False, False))
PERCENTILES = (1, 5, 50, 95, 99)
#: Worst scenes listed per technique and figure.
WORST = 10
#: Plots against scene parameters: (x key in ``record["corpus"]``, x label, y key).
AGAINST = (("groove_density", "groove density (centre-line length per unit area, groove units)", "rel_rmse"),
           ("view_deg", "view angle (median over the surface's pixels, deg)", "facet_agreement"),
           ("view_deg", "view angle (median over the surface's pixels, deg)", "rel_rmse"),
           ("groove_density", "groove density (centre-line length per unit area, groove units)", "facet_agreement"))


def _values(records, key):
    return np.array([r[key] for r in records if isinstance(r.get(key), (int, float))], dtype=np.float64)


def percentiles(values: np.ndarray) -> dict:
    """``{p: value}`` for ``PERCENTILES`` (None when there are no values): linear interpolation."""
    if values.size == 0:
        return {p: None for p in PERCENTILES}
    return {p: float(np.percentile(values, p)) for p in PERCENTILES}


def summary(records: list[dict]) -> dict:
    """Per technique: counts (cases, failed tasks, unjudged, passed/failed verdicts) and per
    figure its percentiles and the indices of its worst records (into ``records``)."""
    out = {}
    for technique in dict.fromkeys(r.get("technique", "?") for r in records):
        mine = [(i, r) for i, r in enumerate(records) if r.get("technique") == technique]
        rows = [r for _, r in mine]
        entry = {"cases": len(rows), "task_errors": sum("task_error" in r for r in rows),
                 "no_judged_pixels": sum(r.get("judged_pixels") == 0 and "task_error" not in r for r in rows),
                 "passed": sum(r.get("passed") is True for r in rows),
                 "failed": sum(r.get("passed") is False for r in rows),
                 "not_judged": sum(r.get("passed") is None for r in rows),
                 "within_validity": sum(r.get("within_validity") is True for r in rows), "figures": {}}
        for key, _, higher, _ in FIGURES:
            have = [(i, r[key]) for i, r in mine if isinstance(r.get(key), (int, float))]
            have.sort(key=lambda x: x[1], reverse=not higher)
            entry["figures"][key] = {"n": len(have), "percentiles": percentiles(np.array([v for _, v in have])),
                                     "worst": [i for i, _ in have[:WORST]]}
        out[technique] = entry
    return out


def _by_kind(rows: list[dict]) -> dict:
    """Per ``record["corpus"]["kind"]`` (corpus files only): cases, cases that missed their
    scene's bounds, p5 of the agreements and p95 of rel_rmse."""
    kinds: dict = {}
    for r in rows:
        kind = r.get("corpus", {}).get("kind") if isinstance(r.get("corpus"), dict) else None
        if kind is not None:
            kinds.setdefault(kind, []).append(r)
    out = {}
    for kind in sorted(kinds):
        mine = kinds[kind]
        entry = {"cases": len(mine), "missed": sum(r.get("passed") is False for r in mine)}
        for key in ("facet_agreement", "shadow_agreement", "groove_agreement"):
            entry[key] = percentiles(_values(mine, key))[5]
        entry["rel_rmse"] = percentiles(_values(mine, "rel_rmse"))[95]
        out[kind] = entry
    return out


def _fmt(v, key="") -> str:
    if v is None:
        return "-"
    return f"{v:.3e}" if key in ("rel_rmse", "flip") else f"{v:.6f}"


def _plots(records, out: Path, technique: str) -> list[tuple[str, str]]:
    """Histograms and scatter plots of one technique's records as PNG under ``out/corpus_plots``;
    returns (path relative to out, caption)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder = out / "corpus_plots"
    folder.mkdir(parents=True, exist_ok=True)
    rows = [r for r in records if r.get("technique") == technique]
    made = []
    fig, axes = plt.subplots(1, len(FIGURES), figsize=(4 * len(FIGURES), 3.2))
    for ax, (key, label, _, log) in zip(axes, FIGURES):
        values = _values(rows, key)
        if values.size:
            if log:
                values = np.log10(np.maximum(values, 1e-12))
                label = f"log10 {label}"
            ax.hist(values, bins=min(40, max(5, values.size // 3)), color="#4a6fa5")
        ax.set_xlabel(label)
        ax.set_ylabel("cases")
        ax.set_title(f"{label} (n={values.size})", fontsize=9)
    fig.tight_layout()
    name = f"corpus_plots/{technique}_histograms.png"
    _save(fig, out / name)
    plt.close(fig)
    made.append((name, f"{technique}: histograms over the corpus"))
    fig, axes = plt.subplots(1, len(AGAINST), figsize=(4 * len(AGAINST), 3.2))
    for ax, (xkey, xlabel, ykey) in zip(axes, AGAINST):
        pts = [(r["corpus"][xkey], r[ykey]) for r in rows
               if isinstance(r.get("corpus"), dict) and isinstance(r["corpus"].get(xkey), (int, float))
               and isinstance(r.get(ykey), (int, float))]
        if pts:
            x, y = np.array(pts).T
            ax.scatter(x, y, s=8, alpha=0.6, color="#a54a4a")
            if ykey == "rel_rmse" and np.all(y > 0):
                ax.set_yscale("log")
        ax.set_xlabel(xlabel, fontsize=8)
        ax.set_ylabel(ykey)
        ax.set_title(f"{ykey} against {xkey} (n={len(pts)})", fontsize=9)
    fig.tight_layout()
    name = f"corpus_plots/{technique}_against_parameters.png"
    _save(fig, out / name)
    plt.close(fig)
    made.append((name, f"{technique}: figures against scene parameters"))
    return made


def _save(fig, path: Path) -> None:
    with atomic_path(path, ".png") as tmp:
        fig.savefig(tmp, format="png", dpi=90)


def write_corpus_report(records: list[dict], out_dir, command: str | None = None, facts: dict | None = None,
                        incomplete: str | None = None) -> Path:
    """``corpus.md`` and ``corpus.html`` (with the plots) in ``out_dir``; returns corpus.html.
    ``incomplete``: why the records are not the whole run ("incomplete: 4 of 12 comparisons
    (...)"), said first on both pages."""
    out = Path(out_dir)
    stats = summary(records)
    md = ["# Corpus: error distributions per technique", ""]
    if incomplete:
        md += [f"**{incomplete}**", ""]
    if command:
        md += [f"Command: `{command}`", ""]
    if facts:
        keys = ("scenes", "ran", "skipped", "workers", "comparisons", "wall_s", "comparisons_per_min", "failed_tasks")
        md += ["Run: " + ", ".join(f"{k} {facts[k]}" for k in keys if k in facts), ""]
    body = []
    for technique, entry in stats.items():
        counts = (f"{entry['cases']} cases; {entry['task_errors']} failed tasks; {entry['no_judged_pixels']} with no judged "
               f"pixel; verdicts: {entry['passed']} passed, {entry['failed']} failed, {entry['not_judged']} not judged; "
               f"{entry['within_validity']} wholly within validity.")
        md += [f"## {technique}", "", counts, "",
               "| figure | n | " + " | ".join(f"p{p}" for p in PERCENTILES) + " |",
               "|---|---|" + "---|" * len(PERCENTILES)]
        for key, label, _, _ in FIGURES:
            fig = entry["figures"][key]
            md.append(f"| {label} | {fig['n']} | " + " | ".join(_fmt(fig["percentiles"][p], key) for p in PERCENTILES) + " |")
        md.append("")
        kinds = _by_kind([r for r in records if r.get("technique") == technique])
        if kinds:
            md += ["By the corpus's kind of pattern (the bad tail: p5 of an agreement, p95 of rel_rmse):", "",
                   "| kind | cases | missed bounds | facet p5 | shadow p5 | groove p5 | rel_rmse p95 |", "|---|---|---|---|---|---|---|"]
            md += [f"| {k} | {v['cases']} | {v['missed']} | {_fmt(v['facet_agreement'])} | {_fmt(v['shadow_agreement'])} | "
                   f"{_fmt(v['groove_agreement'])} | {_fmt(v['rel_rmse'], 'rel_rmse')} |" for k, v in kinds.items()]
            md.append("")
        plots = _plots(records, out, technique)
        md += [f"![{caption}]({path})" for path, caption in plots] + [""]
        section = [f"<h2>{html.escape(technique)}</h2><p>{html.escape(counts)}</p>",
                   "<table><tr><th>figure</th><th>n</th>" + "".join(f"<th>p{p}</th>" for p in PERCENTILES) + "</tr>"]
        for key, label, _, _ in FIGURES:
            fig = entry["figures"][key]
            section.append(f"<tr><td>{label}</td><td>{fig['n']}</td>"
                           + "".join(f"<td>{_fmt(fig['percentiles'][p], key)}</td>" for p in PERCENTILES) + "</tr>")
        section.append("</table>")
        section += [f'<figure><img src="{html.escape(p)}" alt="{html.escape(c)}"><figcaption>{html.escape(c)}'
                    f"</figcaption></figure>" for p, c in plots]
        md += ["Worst scenes (cards in index.html):", ""]
        section.append("<h3>Worst scenes</h3><ul>")
        for key, label, _, _ in FIGURES:
            worst = entry["figures"][key]["worst"]
            links = [f"[{records[i]['scene']} {records[i].get('view')}/{records[i].get('light')} "
                     f"{_fmt(records[i][key], key)}](index.html#rec-{i})" for i in worst]
            md.append(f"- {label}: " + (", ".join(links) or "-"))
            section.append(f"<li>{label}: " + ", ".join(
                f'<a href="index.html#rec-{i}">{html.escape(str(records[i]["scene"]))} '
                f'{html.escape(str(records[i].get("view")))}/{html.escape(str(records[i].get("light")))} '
                f"{_fmt(records[i][key], key)}</a>" for i in worst) + "</li>")
        missed = [(i, r) for i, r in enumerate(records) if r.get("technique") == technique and r.get("passed") is False
                  and "task_error" not in r]
        if missed:
            md.append(f"- missed the scene's bounds ({len(missed)}): " + ", ".join(
                f"[{r['scene']} {r.get('view')}/{r.get('light')}](index.html#rec-{i}) "
                f"({'; '.join(f.split(':')[0] for f in r.get('failures', []))})" for i, r in missed[:3 * WORST]))
        errors = [r for r in records if r.get("technique") == technique and "task_error" in r]
        if errors:
            md.append("- failed tasks: " + ", ".join(f"{r['scene']} ({r['task_error']})" for r in errors[:WORST]))
        md.append("")
        section.append("</ul>")
        body += section
    with atomic_open(out / "corpus.md") as fp:
        fp.write("\n".join(md) + "\n")
    page = out / "corpus.html"
    with atomic_open(page) as fp:
        fp.write("<!doctype html><meta charset='utf-8'><title>Groovebench corpus</title>"
                 "<style>body{font-family:sans-serif;max-width:1400px;margin:1em auto}td,th{padding:2px 8px;"
                 "border-bottom:1px solid #ddd}img{max-width:100%}</style><h1>Corpus: error distributions per "
                 f"technique</h1>{'<p><strong>' + html.escape(incomplete) + '</strong></p>' if incomplete else ''}"
                 f"{'<p><code>' + html.escape(command) + '</code></p>' if command else ''}"
                 + "".join(body))
    return page
