"""The representation matrix: which groove features each registered technique represents.

Every registered technique (``realtime.registry.known()``; a technique added later is picked up
by its name) is compared against the reference on a set of *feature cases*: one view of one scene
under one light that shows one feature of grooved surfaces (``FEATURES``, each with the reason it
shows that feature). Each comparison is the pipeline's own (render, judge and write:
``groovebench.techniques_pipeline.compare_techniques``, one shared reference per case), and its
record gives the cell's figures: facet and shadow agreement, rel_rmse, FLIP, frame time, overhead
against the plain technique, memory. Each cell gets a verdict (``cell_verdict``):

- ``represented``: the record meets the scene's own bounds, the ones the paper's shader is judged
  by (``groovebench.compare.check_record`` with the scene's tolerances: ``scenes/tolerances.py``
  and the scene file's ``[tolerances]``);
- ``approximated``: it misses them, but gets most of the feature right: of the judged pixels whose
  facet (and, separately, shadow state) the feature changes, it gets at least ``APPROXIMATION``'s
  share right (``feature_pixels``: the pixels the plain technique, which draws no grooves, gets
  wrong);
- ``not represented``: neither.

A texel-density sweep (``sweep``) runs every technique that takes a ``resolution`` parameter (a
baked map: texels per groove unit) at ``SWEEP_RESOLUTIONS`` on ``SWEEP_FEATURE``, beside the
paper's shader at its own memory: error against memory.

Outputs (``run_matrix``): ``matrix.json`` (``reports.matrix`` reads it), ``matrix.md``,
``matrix.html`` (cells coloured by verdict, linking to the comparison cards of
``cases/index.html``), ``sweep.png``, and the comparisons' own report under ``cases/`` (and
``sweep/``).
"""

from __future__ import annotations

import platform
import time
from dataclasses import dataclass, replace
from pathlib import Path

from groovebench import data_files
from groovebench.compare import Settings, check_record
from groovebench.techniques_pipeline import compare_techniques, prepare_techniques
from groovebench.timing import time_records
from realtime.registry import TechniqueSpec, known, parameters
from scenes.errors import GroovebenchError
from scenes.loader import load_scene
from scenes.model import Scene


class MatrixError(GroovebenchError, ValueError):
    """A matrix run that cannot be made: an unknown feature, or a feature's scene without its view."""


@dataclass(frozen=True)
class Feature:
    """One feature case: ``scene`` (a scene file shipped with the package, by its path in the
    repository: ``groovebench.data_files.shipped``), its ``view`` and ``light``, and why that
    case shows the feature."""

    name: str
    scene: str
    view: str
    light: str
    reason: str


#: The feature cases, in the matrix's column order. Views are the scenes' close or oblique ones,
#: where the feature fills much of the image (every agreement is a share of the judged pixels).
FEATURES = (
    Feature("isolated_v", "scenes/catalogue/v_groove.toml", "oblique", "key",
            "one V groove across the plane, nothing else: two sloped facets, the simplest groove"),
    Feature("square_walls", "scenes/catalogue/square_groove.toml", "oblique", "key",
            "vertical walls and a flat floor: a wall hides part of the floor (occlusion) and is a facet of its own"),
    Feature("lipped_protrusion", "scenes/catalogue/lipped_scratch.toml", "oblique", "key",
            "lips raised above the base surface either side of a V: material above h = 0 that hides the base behind it"),
    Feature("crossings", "scenes/catalogue/fig7_intersection.toml", "close", "key",
            "two V grooves crossing at right angles (paper Fig. 7, intersection), seen close"),
    Feature("ends", "scenes/catalogue/fig7_isolated_end.toml", "close", "key",
            "a lipped scratch that stops mid-view (paper Fig. 7, isolated end): the perpendicular cap's facets"),
    Feature("t_junctions", "scenes/catalogue/fig7_intersected_end.toml", "close", "key",
            "a V groove ending on a through V groove (paper Fig. 7, intersected end): the seamless T"),
    Feature("corners", "scenes/catalogue/fig7_corner.toml", "close", "key",
            "a square groove turning by 90 degrees (paper Fig. 7, corner): the miter cap between two walls"),
    Feature("grazing_view", "scenes/catalogue/square_groove.toml", "grazing", "key",
            "the square groove seen near the grid's maximum angle: walls hide most of the floor, parallax is largest"),
    Feature("grazing_light", "scenes/catalogue/square_groove.toml", "oblique", "low_sun",
            "the square groove under a low sun: walls cast shadows onto the floor"),
    Feature("sphere", "scenes/paper/fig10_top.toml", "closeup", "key",
            "grooves on a sphere, close (paper Fig. 10 top; the depth sweep's view): the curved surface's own error"),
    Feature("house", "scenes/paper/fig11_house.toml", "bottom_right", "sun",
            "the paper's house (Fig. 11), its close-up: tiled brickwork on a mesh of walls, face materials"),
)

VERDICTS = ("represented", "approximated", "not represented")

#: The technique that draws no grooves: its wrong pixels are the pixels each feature changes.
ZERO_TECHNIQUE = "plain"


@dataclass(frozen=True)
class Threshold:
    value: float
    reason: str


#: ``approximated``: the least share of the feature's pixels (``feature_pixels``) a technique
#: gets right, per agreement, below the scene's bounds.
APPROXIMATION = {
    "facet": Threshold(0.9, "nine in ten of the pixels whose facet the feature changes see the true facet "
                            "(within normal_agreement_deg): the shape reads right, edges may be off by "
                            "texels. A share of all judged pixels would not do: a thin V covers some 6 % "
                            "of its view, so a plane without grooves (plain) agrees on 94 % of them"),
    "shadow": Threshold(0.9, "nine in ten of the pixels whose shadow state the grooves change have it right "
                             "(a feature without cast shadows in view has none: then at most bound_min_pixels "
                             "may be wrong)"),
}

#: The texel-density sweep: the feature, and texels per groove unit of a baked map.
SWEEP_FEATURE = "crossings"
SWEEP_RESOLUTIONS = (64, 128, 256, 512, 1024)
#: The matrix's default image size: the whole matrix with three techniques in a few CPU minutes.
DEFAULT_SIZE = (96, 72)
#: Frame timing per cell: a few interleaved rounds (the overhead ratio is technique over plain,
#: measured in one run, so it needs no long run to be comparable).
TIMING = dict(timing_frames=8, timing_warmup=2, timing_rounds=2, timing_budget_ms=100.0)


def features(names=None) -> tuple[Feature, ...]:
    """``FEATURES``, or those named (``MatrixError`` for a name not among them), in table order."""
    if names is None:
        return FEATURES
    table = {f.name: f for f in FEATURES}
    unknown = [n for n in names if n not in table]
    if unknown:
        raise MatrixError(f"feature(s) {', '.join(unknown)} unknown; known: {', '.join(table)}")
    return tuple(f for f in FEATURES if f.name in names)


def check_features(feature_names=None) -> dict[str, Scene]:
    """The chosen features' scenes, loaded and validated, by file (``MatrixError`` for a feature
    whose scene lacks its view or light)."""
    chosen = features(feature_names)
    scenes = {f.scene: load_scene(data_files.shipped(f.scene)) for f in chosen}
    for f in chosen:
        scene = scenes[f.scene]
        if f.view not in [v.name for v in scene.views] or f.light not in [lt.name for lt in scene.lights]:
            raise MatrixError(f"feature {f.name}: {f.scene} has no view {f.view!r} or no light {f.light!r}")
    return scenes


def feature_pixels(zero: dict, kind: str) -> int:
    """Judged pixels whose ``kind`` ('facet', 'shadow') a feature changes: those the plain
    technique's record (``zero``) gets wrong."""
    return _wrong(zero, kind)


def _wrong(record: dict, kind: str) -> int:
    return int(round((1.0 - record[f"{kind}_agreement"]) * record["agreement_pixels"]))


def cell_verdict(scene: Scene, record: dict, zero: dict) -> dict:
    """The verdict of one cell, from the technique's record and the plain technique's record of the
    same case (``zero``; both judged on the same pixels): ``verdict`` (one of ``VERDICTS``),
    ``failures`` (the scene's bounds missed, ``check_record``), per agreement kind the feature's
    pixels, the pixels wrong, the share of the feature's pixels right (``*_recovered``, None where
    the feature has none) and the most that may be wrong for ``approximated``; ``why`` in words."""
    failures = check_record(scene, record)
    out = {"failures": failures}
    if not failures:
        return {**out, "verdict": "represented", "why": "within the scene's bounds"}
    if record.get("facet_agreement") is None or zero.get("facet_agreement") is None:
        return {**out, "verdict": "not represented", "why": "no geometric agreement measured"}
    floor = int(scene.tolerance("bound_min_pixels").value)
    short = []
    for kind, threshold in APPROXIMATION.items():
        changed, wrong = feature_pixels(zero, kind), _wrong(record, kind)
        allowed = max(int((1.0 - threshold.value) * changed + 1e-9), floor)
        out[f"{kind}_feature_pixels"], out[f"{kind}_wrong_pixels"] = changed, wrong
        out[f"{kind}_allowed_pixels"] = allowed
        out[f"{kind}_recovered"] = None if changed == 0 else 1.0 - wrong / changed
        if wrong > allowed:
            short.append(f"{kind}: {wrong} wrong of the feature's {changed} pixels, at most {allowed} allowed")
    if short:
        return {**out, "verdict": "not represented", "why": "; ".join(short)}
    return {**out, "verdict": "approximated",
            "why": f"outside the scene's bounds ({len(failures)} missed), within the approximation thresholds"}


def _settings(size) -> Settings:
    return Settings(mode="center", size=tuple(size), **TIMING)


def _cell(record: dict, index: int, feature: Feature, verdict: dict) -> dict:
    keys = ("technique", "facet_agreement", "shadow_agreement", "groove_agreement", "height_agreement",
            "rel_rmse", "flip", "frame_ms", "plain_frame_ms", "overhead_ratio", "timing_size", "memory_kb",
            "memory_rule", "judged_pixels", "technique_params")
    return {"feature": feature.name, **{k: record.get(k) for k in keys}, **verdict,
            "card": f"cases/index.html#rec-{index}", "images": {k: f"cases/{v}" for k, v in record["images"].items()}}


def run_matrix(out: Path, size=DEFAULT_SIZE, technique_names=None, feature_names=None, command: str = "",
               progress=print, sweep: bool = True) -> dict:
    """Run the matrix (every technique of ``technique_names``, default ``known()``, on every feature
    of ``feature_names``, default all) and, with ``sweep``, the texel-density sweep; write the
    outputs under ``out`` and return the matrix (what ``matrix.json`` holds)."""
    from reports.html import write_html_report
    from reports.matrix import write_matrix
    from reports.results import write_json

    names = list(technique_names or known())
    chosen = features(feature_names)
    # plain is every cell's zero: run it even where it is not asked for (its cells then not shown)
    run_names = names if ZERO_TECHNIQUE in names else names + [ZERO_TECHNIQUE]
    scenes = check_features(feature_names)
    settings = _settings(size)
    cases = out / "cases"
    cases.mkdir(parents=True, exist_ok=True)
    records, cells, start = [], [], time.perf_counter()
    total = len(chosen) * len(names)
    prepared_by_scene = {}
    for f in chosen:
        scene = scenes[f.scene]
        if f.scene not in prepared_by_scene:  # features of one scene share its prepared techniques
            prepared_by_scene[f.scene] = prepare_techniques(scene, [TechniqueSpec(n) for n in run_names])
        prepared = prepared_by_scene[f.scene]
        t0 = time.perf_counter()
        case = compare_techniques(scene, prepared, scene.view(f.view), scene.light(f.light), settings, cases)
        time_records(scene, prepared, case, settings)  # the cost beside the accuracy, each technique once
        zero = next(r for r in case if r["technique"] == ZERO_TECHNIQUE)
        for record in case:
            record["matrix_feature"] = f.name
            records.append(record)
            if record["technique"] not in names:
                continue
            cell = _cell(record, len(records) - 1, f, cell_verdict(scene, record, zero))
            cells.append(cell)
            progress(f"[{len(cells)}/{total}] {f.name} {cell['technique']}: {cell['verdict']} (facets "
                     f"{_pct(cell['facet_agreement'])}, shadows {_pct(cell['shadow_agreement'])}, rel_rmse "
                     f"{_num(cell['rel_rmse'])}, FLIP {_num(cell['flip'])}, {cell['memory_kb']:.1f} KB, "
                     f"overhead {cell['overhead_ratio']:.2f}x) ({time.perf_counter() - t0:.1f} s)")
        write_json(cases / "results.json", records)
        write_html_report(records, cases, title="Groovebench: the representation matrix's comparisons",
                          command=command)
    matrix = {
        "command": command, "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "host": platform.node(),
        "gl_renderer": records[0]["gl_renderer"] if records else None, "size": "x".join(map(str, size)),
        "techniques": names, "verdicts": list(VERDICTS),
        "features": [{"name": f.name, "scene": f.scene, "view": f.view, "light": f.light, "reason": f.reason}
                     for f in chosen],
        "thresholds": {k: {"value": t.value, "reason": t.reason} for k, t in APPROXIMATION.items()},
        "zero_technique": ZERO_TECHNIQUE,
        "cells": cells, "sweep": None,
    }
    if sweep:
        matrix["sweep"] = run_sweep(out, size, names, progress)
    matrix["elapsed_s"] = time.perf_counter() - start
    write_matrix(matrix, out)
    return matrix


def baked_techniques(names) -> list[str]:
    """The techniques among ``names`` that take a ``resolution`` parameter (a baked map)."""
    return [n for n in names if "resolution" in parameters(n)]


def run_sweep(out: Path, size, names, progress=print) -> dict:
    """Every baked technique of ``names`` at each of ``SWEEP_RESOLUTIONS`` on ``SWEEP_FEATURE``,
    and the paper's shader (``grooves``, when among ``names``) at its own memory: per point the
    technique, its label, resolution, memory (KB), rel_rmse, FLIP and facet agreement."""
    from reports.html import write_html_report
    from reports.results import write_json

    f = features([SWEEP_FEATURE])[0]
    scene = load_scene(data_files.shipped(f.scene))
    specs = [TechniqueSpec(n, (("resolution", r),)) for n in baked_techniques(names) for r in SWEEP_RESOLUTIONS]
    if "grooves" in names:
        specs.append(TechniqueSpec("grooves"))
    # frame times are the matrix's: the sweep measures error against memory
    settings = replace(_settings(size), timing_frames=1, timing_rounds=1, timing_warmup=0, timing_budget_ms=0.0)
    folder = out / "sweep"
    folder.mkdir(parents=True, exist_ok=True)
    points, records = [], []
    for spec in specs:
        prepared = prepare_techniques(scene, [spec])
        (record,) = compare_techniques(scene, prepared, scene.view(f.view), scene.light(f.light), settings, folder)
        records.append(record)
        points.append({"technique": spec.name, "label": spec.label, "resolution": spec.kwargs.get("resolution"),
                       "memory_kb": record["memory_kb"], "rel_rmse": record["rel_rmse"], "flip": record["flip"],
                       "facet_agreement": record["facet_agreement"], "shadow_agreement": record["shadow_agreement"]})
        progress(f"sweep {f.name} {spec.label}: {record['memory_kb']:.1f} KB, rel_rmse {_num(record['rel_rmse'])}, "
                 f"FLIP {_num(record['flip'])}, facets {_pct(record['facet_agreement'])}")
    write_json(folder / "results.json", records)
    write_html_report(records, folder, title="Groovebench: the texel-density sweep's comparisons")
    return {"feature": f.name, "resolutions": list(SWEEP_RESOLUTIONS), "points": points}


def _pct(value) -> str:
    return "-" if value is None else f"{100 * value:.2f}%"


def _num(value) -> str:
    return "-" if value is None else f"{value:.3g}"
