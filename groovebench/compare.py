"""One comparison: a scene's view under a light, rendered by a real-time technique and by the
reference, measured, and written out as images plus one result record.

This is the only module that sees both renderers; it hands their ``Frame`` objects to the pure
functions of ``metrics`` and the writers of ``reports``.
"""

from __future__ import annotations

import platform
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

import metrics
from groovebench import cpu_lock
from groovebench.timing import NOT_TIMED, is_speed_case, timing_size
from groovebench.judge_mask import judge_pixels
from groovebench.refcache import cached_reference, scene_content_hash
from metrics.maps import MISMATCH_COLOURS, diff_x16, error_map_rgb, magma_rgb, mismatch_classes_rgb, preview_srgb
from realtime.technique import PreparedScene, TechniqueFacts
from reports.exr import write_exr
from reports._atomic import inside
from reports.images import write_png
from scenes.camera import base_angles, base_points
from scenes.frames import Frame
from scenes.model import Camera, Light, Scene


def _res(value) -> str | None:
    return None if value is None else "x".join(map(str, value))


def record_fields(facts: TechniqueFacts) -> dict:
    """The technique's part of a record: its name, memory and the rule it is counted by, timing
    method, and its own facts where it has them (``None`` where not: the grid and data resolution
    and cell limits of the paper's shader, the normal map's resolution and mip levels), and the
    parameters it was built with (``technique_params``, set by
    ``groovebench.techniques_pipeline.prepare_techniques``; {} for its defaults). Memory in KB
    (1024 B)."""
    extras = facts.extras
    return {
        "technique": facts.name,
        "memory_kb": facts.memory_kb,
        "memory_bytes": facts.memory_bytes,
        "memory_rule": facts.memory_rule,
        "grid_res": _res(extras.get("grid_res")),
        "data_res": _res(extras.get("data_res")),
        "max_cell_elements": extras.get("max_cell_elements"),
        "texels_used": extras.get("texels_used"),
        "cell_entries": extras.get("cell_entries"),
        "blocks": extras.get("blocks"),
        "grid_texture_res": _res(extras.get("grid_texture_res")),
        "map_res": _res(extras.get("resolution")),
        "mip_levels": extras.get("mip_levels"),
        "technique_params": dict(extras.get("technique_params") or {}),
    }


@dataclass(frozen=True)
class Settings:
    """How to compare. ``mode``: 'center' (one sample at each pixel centre, AOVs compared) or
    'area' (pixel-area average: the reference with ``spp`` stratified samples, the technique with
    a ``k x k`` grid). ``size``: (width, height) overriding the scene's resolution. Timing:
    ``timing_frames`` frames after ``timing_warmup``, median, of the deployed programs (and of the
    AOV programs, ``aov_timing``); 0: frames are not timed (``NOT_TIMED``)."""

    mode: str = "center"
    size: tuple[int, int] | None = None
    spp: int = 64
    k: int = 4
    timing_frames: int = 30
    timing_warmup: int = 5
    seed: int = 0
    #: Frames are timed in this many interleaved rounds of plain and groove shader: a burst of
    #: load from elsewhere then slows both, not just one of them.
    timing_rounds: int = 4
    #: ... and more rounds (up to 16x as many) until the groove shader's timed frames add up to
    #: this many ms: the minimum of a few 5 ms frames varies by 2x on a busy machine, of 40 not.
    timing_budget_ms: float = 200.0
    #: Time the AOV programs too (the ``aov_`` figures), in the same rounds as the deployed ones.
    aov_timing: bool = True
    #: ... but no round past the first once this many seconds of timing have passed: on a GPU a
    #: sub-millisecond frame never fills ``timing_budget_ms``, and 16 x ``timing_rounds`` rounds
    #: of both programs took most of a comparison's 69 s on an H100 (each round paid a warm-up
    #: then); on llvmpipe a 480x360 groove frame takes 20-100 ms, and four rounds of four
    #: programs took 6-10 s a scene.
    timing_wall_s: float = 1.0
    #: ... and 0.25 s on a software rasteriser, where frame times are CPU work and indicative
    #: only: at 1 s the timing stage was 65 s of the 94 s warm main job on 2 cores (60 timings);
    #: three frames of each program still make a median there (``timing.FIRST_ROUND_FRAMES``).
    software_timing_wall_s: float = 0.25

    def __post_init__(self):
        if self.mode not in ("center", "area"):
            raise ValueError(f"mode must be 'center' or 'area', got {self.mode!r}")
        root = int(round(self.spp ** 0.5))
        if root * root != self.spp:
            raise ValueError(f"spp must be a square number (stratified samples), got {self.spp}")


def reference_frame(scene: Scene, view: Camera, light: Light, settings: Settings) -> Frame:
    """The reference render, from the on-disk cache when this exact render was made before
    (``groovebench.refcache``: keyed by scene content, versions, variant, sampling, code)."""
    from reference.render import render_area, render_center

    def render():
        if settings.mode == "center":
            return render_center(scene, view, light)
        return render_area(scene, view, light, spp=settings.spp, seed=settings.seed)

    return cached_reference(scene, view, light, settings.mode, settings.spp, settings.seed, render)


def compare_view(scene: Scene, prepared: PreparedScene, view: Camera, light: Light, settings: Settings,
                 out_dir: Path, reference: Frame | None = None) -> dict:
    """One view under one light, in three steps: render both sides, judge (every figure of the
    record), write (images, and the record's image paths). Returns the result record, its timing
    fields ``NOT_TIMED`` (timing is its own stage, ``groovebench.timing.time_records``).
    ``reference``: the reference frame when the caller rendered it already."""
    with cpu_lock.shared():
        rendered = render_case(scene, prepared, view, light, settings, reference)
        judged = judge_case(rendered, prepared, settings)
        return write_case(rendered, judged, settings, out_dir)


@dataclass(frozen=True)
class Rendered:
    """Both sides of one case, at the size compared: the scene and view resized to it."""

    scene: Scene
    view: Camera
    light: Light
    reference: Frame
    realtime: Frame


@dataclass(frozen=True)
class Judged:
    """A case's record without its images, and what the images are drawn from: the judged
    pixels, FLIP's per-pixel error map (None with no judged pixel) and the per-pixel geometric
    agreements (None where either side has no AOVs or no pixel is judged)."""

    record: dict
    mask: np.ndarray
    flip_map: np.ndarray | None
    agreements: dict | None


def render_case(scene: Scene, prepared: PreparedScene, view: Camera, light: Light, settings: Settings,
                reference: Frame | None = None) -> Rendered:
    """Render the reference (cached, or the one given) and the technique, at ``settings.size``
    where it is set."""
    if settings.size is not None:
        scene = scene.with_resolution(*settings.size)
        view = scene.view(view.name)
    reference = reference if reference is not None else reference_frame(scene, view, light, settings)
    realtime = prepared.render(view, light, settings.mode, settings.k)
    return Rendered(scene, view, light, reference, realtime)


def judge_case(rendered: Rendered, prepared: PreparedScene, settings: Settings) -> Judged:
    """Every figure of the record, from the two frames, the judged mask and the scene: image
    errors, robust counts, silhouette numbers, geometric agreements, the error map's scale, and
    the case's facts (sizes, versions, timing). ``passed`` is left None for the caller's verdict;
    a case with no judged pixel fails, saying why."""
    scene, view, light = rendered.scene, rendered.view, rendered.light
    reference, realtime = rendered.reference, rendered.realtime
    width, height = view.resolution
    base = base_points(scene.surface, view)
    # judged: pixels whose rays stay clear of the slab's sides; valid: within their cell's reach
    judged = judge_pixels(scene, view, light, base, prepared.facts.get("cell_reach"))
    mask = judged.mask
    view_deg, _ = base_angles(scene.surface, view, light, base)
    max_angle = scene.grid.max_angle_deg
    silhouette = silhouette_numbers(scene, base[1], view_deg, realtime, reference)
    if silhouette:
        mask = mask & ~silhouette.pop("band")
    empty = judged.reason or (None if mask.any() else "every pixel clear of the surface's edges lies in "
                                                      "the silhouette band")
    test, ref = realtime.radiance, reference.radiance
    flip = None if empty else metrics.flip_hdr(np.where(mask[..., None], test, 0).astype(np.float32),
                                               np.where(mask[..., None], ref, 0).astype(np.float32))
    measured = (lambda f: None) if empty else (lambda f: f(test, ref, mask))

    record = {
        "scene": scene.name,
        "scene_file": str(scene.source),
        "scene_hash": scene_content_hash(scene),
        "view": view.name,
        "light": light.name,
        "mode": settings.mode,
        "width": width,
        "height": height,
        "samples_reference": reference.samples,
        "samples_realtime": realtime.samples,
        "rmse": measured(metrics.rmse),
        "rel_rmse": measured(metrics.rel_rmse),
        "max_abs_error": measured(metrics.max_abs_error),
        "reference_peak": float(ref[mask].max()) if mask.any() else 0.0,
        "psnr": measured(metrics.psnr),
        "ssim": measured(metrics.ssim),
        "flip": None if flip is None else flip.mean,
        "flip_parameters": None if flip is None else flip.parameters,
        **(empty_figures() if empty else robust_figures(scene, test, ref, mask, flip.error_map, settings.mode)),
        "facet_agreement": None,
        "shadow_agreement": None,
        "groove_agreement": None,
        "height_agreement": None,
        "masked_fraction": float(1.0 - mask.mean()),
        **silhouette,
        "within_validity": None if empty or judged.valid is None else bool(judged.valid[mask].all()),
        "validity_fraction": None if empty or judged.valid is None else float(judged.valid[mask].mean()),
        "max_angle_deg": max_angle,
        **NOT_TIMED,
        "speed_case": is_speed_case(scene, view, light, settings.mode),
        "timing_size": "x".join(map(str, timing_size(scene, view))),
        "gl_renderer": prepared.facts["gl_renderer"],
        "mitsuba_variant": reference.info.get("mitsuba_variant", ""),
        "mitsuba_version": reference.info.get("mitsuba_version", ""),
        "drjit_version": reference.info.get("drjit_version", ""),
        "seed": settings.seed,
        "reference_cached": reference.info.get("cached") == "true",
        **record_fields(prepared.technique_facts),
        "reference_render_s": reference.timings.get("render_s"),
        "csg_build_s": reference.timings.get("build_s"),
        "realtime_render_s": realtime.timings.get("render_s"),
        "host": platform.node(),
        "time": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "passed": None,
        # a comparison with nothing to judge fails, saying why (the callers keep these failures)
        "failures": [f"no judged pixels: {empty}"] if empty else [],
    }
    # the scale error.png is drawn at (write_case), a figure of the record
    _, record["error_scale"] = error_map_rgb(*_masked(test, ref, mask))

    agreements = None
    if realtime.has_aovs and reference.has_aovs and not empty:
        agreements = geometric_agreement(scene, realtime, reference, mask, view.position)
        for kind, agreement in agreements.items():
            record[f"{kind}_agreement"] = agreement.fraction
        # pixels judged: the regression tolerance of an agreement is a number of these
        record["agreement_pixels"] = agreements["facet"].n_pixels
    return Judged(record, mask, None if flip is None else flip.error_map, agreements)


def _masked(test: np.ndarray, ref: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Both radiance images with the pixels not judged set to 0."""
    return np.where(mask[..., None], test, 0), np.where(mask[..., None], ref, 0)


def write_case(rendered: Rendered, judged: Judged, settings: Settings, out_dir: Path) -> dict:
    """Write the case's images (both frames as EXR with their AOVs; previews, error, FLIP, diff and
    mismatch maps as PNG) under ``case_folder``; returns the record with their paths (relative to
    ``out_dir``) and the mismatch map's legend. Changes no figure."""
    scene, view, light = rendered.scene, rendered.view, rendered.light
    realtime, reference = rendered.realtime, rendered.reference
    record, mask = dict(judged.record), judged.mask
    width, height = view.resolution
    test, ref = realtime.radiance, reference.radiance
    target = case_folder(out_dir, scene, view, light, settings, record["technique"])
    target.mkdir(parents=True, exist_ok=True)
    folder = target.relative_to(out_dir)
    images = {
        "realtime_exr": _write_frame_exr(out_dir, folder / "realtime.exr", realtime),
        "reference_exr": _write_frame_exr(out_dir, folder / "reference.exr", reference),
    }
    # with no judged pixel the previews are exposed for the whole image
    exposure = 1.0 / max(record["reference_peak"] if mask.any() else float(ref.max(initial=0.0)), 1e-12)
    masked_test, masked_ref = _masked(test, ref, mask)
    write_png(out_dir / folder / "realtime.png", preview_srgb(test, exposure))
    write_png(out_dir / folder / "reference.png", preview_srgb(ref, exposure))
    write_png(out_dir / folder / "error.png", error_map_rgb(masked_test, masked_ref, record["error_scale"])[0])
    flip_map = judged.flip_map if judged.flip_map is not None else np.zeros((height, width))
    write_png(out_dir / folder / "flip.png", magma_rgb(flip_map))
    write_png(out_dir / folder / "diff.png", diff_x16(masked_test * exposure, masked_ref * exposure))
    for key in ("realtime_png", "reference_png", "error_png", "diff_png", "flip_png"):
        images[key] = str(folder / f"{key.split('_')[0]}.png")
    if judged.agreements is not None:
        write_png(out_dir / folder / "mismatch.png", mismatch_classes_rgb(
            {kind: a.disagree_map for kind, a in judged.agreements.items()}, preview_srgb(ref, exposure)))
        images["mismatch_png"] = str(folder / "mismatch.png")
        record["mismatch_legend"] = {kind: "#%02x%02x%02x" % MISMATCH_COLOURS[kind] for kind in judged.agreements}
    record["images"] = {k: str(v) for k, v in images.items()}
    return record


def case_folder(out_dir: Path, scene: Scene, view: Camera, light: Light, settings: Settings,
                technique: str) -> Path:
    """Where a comparison's images go: ``out_dir/SCENE/TECHNIQUE/VIEW-LIGHT-MODE`` (plus the
    sampling in area mode). ``OutputPathError`` (``reports._atomic.inside``) when a name is not one plain
    folder name or the folder would lie outside ``out_dir``."""
    sampling = "" if settings.mode == "center" else f"-n{settings.spp}-k{settings.k}"
    return inside(out_dir, scene.name, technique, f"{view.name}-{light.name}-{settings.mode}{sampling}")


def silhouette_numbers(scene: Scene, base_hit: np.ndarray, view_deg: np.ndarray, realtime: Frame,
                       reference: Frame) -> dict:
    """On a curved surface, the silhouette band (``metrics.silhouette_band``) is judged apart from
    the interior: its coverage agreement (does each side see the surface at all) and its radiance
    error, and the interior metrics leave it out. On a piecewise-flat surface (a plane, a flat
    mesh) the outline is the surface's edge, which the judged mask (``groovebench.judge_mask``)
    already leaves out, and the grooves cannot move it. Returns {} when there is nothing to judge (a
    piecewise-flat surface, or no coverage AOVs); else the numbers and ``band``."""
    if scene.surface.piecewise_affine or realtime.hit is None or reference.hit is None:
        return {}
    band = metrics.silhouette_band(base_hit, view_deg, scene.grid.max_angle_deg, reference.hit)
    out = {"band": band, "silhouette_pixels": int(band.sum()),
           "silhouette_coverage_agreement": float(np.mean(realtime.hit[band] == reference.hit[band])) if band.any() else None,
           "silhouette_rel_rmse": None}
    if band.any() and np.any(reference.radiance[band] > 0):
        out["silhouette_rel_rmse"] = metrics.rel_rmse(realtime.radiance, reference.radiance, band)
    return out


def geometric_agreement(scene: Scene, realtime: Frame, reference: Frame, mask: np.ndarray, eye) -> dict:
    """Per-pixel agreement of what is seen: facet (normal), groove, hit height, shadow state.
    ``eye``: the camera's position (world), for the height tolerance's conditioning."""
    def groove_points(frame):
        return scene.surface.to_groove(np.nan_to_num(frame.position, nan=0.0))

    hits = (realtime.hit, reference.hit)
    ref_points = groove_points(reference)
    return {
        "facet": metrics.normal_agreement(realtime.normal, reference.normal, *hits, mask,
                                          scene.tolerance("normal_agreement_deg").value),
        "groove": metrics.label_agreement(realtime.groove, reference.groove, *hits, mask,
                                          near_tie_labels(scene, reference, ref_points, realtime, mask)),
        "height": metrics.height_agreement(groove_points(realtime)[..., 2], ref_points[..., 2], *hits, mask,
                                           height_tolerance(scene, reference, ref_points, realtime.hit, eye)),
        "shadow": metrics.shadow_agreement(realtime.lit, reference.lit, *hits, mask),
    }


#: Groove units: two grooves' surfaces through one point closer than this are an exact tie, where
#: the tie rule decides the label (DESIGN.md, "Ties"; the reference's own ON_FACE_TOL).
EXACT_TIE = 1e-9


def near_tie_labels(scene: Scene, reference: Frame, ref_points: np.ndarray, realtime: Frame,
                    mask: np.ndarray) -> np.ndarray:
    """(H, W) bool: pixels where the technique's groove label differs from the reference's but
    either could be seen: both grooves' own surfaces pass within ``height_agreement_tol`` of the
    reference's point (``scenes.geometry.groove_surface_distance``) and they are no exact tie
    (distances more than ``EXACT_TIE`` apart; at an exact tie the tie rule decides). Two
    collinear grooves whose endpoints are written to 6 decimals lie 1e-7 apart: the truth labels
    the deeper one, the shader, whose float32 cannot tell 1e-7, the lower index."""
    from scenes.geometry import groove_surface_distance

    out = np.zeros(mask.shape, dtype=bool)
    differ = mask & reference.hit & realtime.hit & (realtime.groove != reference.groove)
    if not differ.any():
        return out
    points = ref_points[differ]
    theirs = groove_surface_distance(scene, points, realtime.groove[differ])
    ours = groove_surface_distance(scene, points, reference.groove[differ])
    tol = scene.tolerance("height_agreement_tol").value
    out[differ] = (theirs <= tol) & (ours <= tol) & (np.abs(theirs - ours) > EXACT_TIE)
    return out


def height_tolerance(scene: Scene, reference: Frame, ref_points: np.ndarray, realtime_hit: np.ndarray,
                     eye) -> np.ndarray:
    """(H, W) groove units: how far two hit heights may differ and still be the same point.
    ``height_agreement_tol`` plus ``height_agreement_position_ulps`` float32 roundings of the
    pattern's largest coordinate, times the conditioning of the reference's hit
    (``metrics.height_conditioning``: the eye ray and the face's normal, both taken to groove
    space through the surface's exact Jacobian at the hit). Only pixels both sides hit are
    computed (elsewhere the fixed part)."""
    fixed = scene.tolerance("height_agreement_tol").value
    position = scene.tolerance("height_agreement_position_ulps").value * 2.0 ** -24 * max(1, *scene.surface.tiles)
    tol = np.full(reference.hit.shape, fixed)
    both = reference.hit & realtime_hit
    if not both.any():
        return tol
    points = ref_points[both]
    jac = scene.surface.jacobian_at(points[:, :2] / np.asarray(scene.surface.tiles, dtype=np.float64))
    ray = np.linalg.solve(jac, (reference.position[both] - np.asarray(eye, dtype=np.float64))[..., None])[..., 0]
    # a normal is a covector: to groove space by the Jacobian's transpose
    normal = np.einsum("nji,nj->ni", jac, reference.normal[both].astype(np.float64))
    tol[both] = fixed + position * metrics.height_conditioning(ray, normal)
    return tol


def _write_frame_exr(out_dir: Path, relative: Path, frame: Frame) -> str:
    """Write ``frame`` to ``out_dir/relative``; returns ``relative`` (the record's image path)."""
    channels = {"radiance": frame.radiance.astype(np.float32)}
    if frame.has_aovs:
        channels["normal"] = frame.normal.astype(np.float32)
        channels["position"] = np.nan_to_num(frame.position, nan=0.0).astype(np.float32)
        channels["hit"] = frame.hit.astype(np.float32)
        channels["lit"] = frame.lit.astype(np.float32)
        channels["groove"] = frame.groove.astype(np.float32)
    write_exr(out_dir / relative, channels)
    return str(relative)


def robust_figures(scene: Scene, test: np.ndarray, ref: np.ndarray, mask: np.ndarray, flip_map: np.ndarray,
                   mode: str) -> dict:
    """The statistics a few pixels cannot carry, over the judged pixels (``mask``): how many
    pixels' relative error (``metrics.pixel_rel_error``, against the scene's
    ``pixel_error_floor_of_peak``) is over the mode's per-pixel threshold, and FLIP's median,
    95th and 99th percentiles. ``check_record`` bounds the first; rel_rmse is reported beside."""
    prefix = "" if mode == "center" else "area_"
    threshold = scene.tolerance(f"{prefix}pixel_error_threshold").value
    errors = metrics.pixel_rel_error(test, ref, mask, scene.tolerance("pixel_error_floor_of_peak").value)
    over = metrics.pixels_over(errors, threshold, mask)
    flip = metrics.masked_percentiles(flip_map, mask, (50.0, 95.0, 99.0))
    return {"judged_pixels": over.n_pixels, "pixel_error_threshold": float(threshold),
            "pixels_over_threshold": over.n_over, "fraction_over_threshold": over.fraction,
            "flip_p50": flip[50.0], "flip_p95": flip[95.0], "flip_p99": flip[99.0]}


def empty_figures() -> dict:
    """``robust_figures``' keys for a comparison with no judged pixel: 0 judged, the rest null."""
    return {"judged_pixels": 0, "pixel_error_threshold": None, "pixels_over_threshold": None,
            "fraction_over_threshold": None, "flip_p50": None, "flip_p95": None, "flip_p99": None}


def _count_bound(scene: Scene, name: str, n_bad: int, n_pixels: int, tolerance_key: str, agreement: bool) -> str | None:
    """One count bound: ``n_bad`` of ``n_pixels`` may be wrong up to ``metrics.allowed_pixels``
    of the tolerance's fraction (for an agreement bound, 1 - its value) and the scene's
    ``bound_min_pixels``. Returns the failure message, or None when it holds."""
    tol, floor = scene.tolerance(tolerance_key), scene.tolerance("bound_min_pixels")
    fraction = 1.0 - tol.value if agreement else tol.value
    allowed = metrics.allowed_pixels(n_pixels, max(0.0, fraction), int(floor.value))
    if n_bad <= allowed:
        return None
    bound = f">= {tol.value:g}" if agreement else f"<= {tol.value:g}"
    return (f"{name}: {n_bad} of {n_pixels} pixels wrong ({n_bad / n_pixels:.4g}), at most {allowed} allowed "
            f"(fraction {bound}, or {int(floor.value)} pixels on a small image: {tol.reason})")


def _wrong(fraction: float, n_pixels: int) -> int:
    """Pixels that disagree, from an agreement fraction (n - k) / n of n pixels."""
    return int(round((1.0 - fraction) * n_pixels))


#: The sampling the area-mode bounds were measured at (reference samples per pixel, real-time
#: samples per pixel): the CI's and the baselines'. With fewer samples on either side the gap is
#: sampling noise the bound does not know, and is not judged (tests/test_accuracy.py checks that
#: it shrinks as the samples grow); with more it only shrinks.
AREA_BOUND_SAMPLES = (64, 16)


def check_record(scene: Scene, record: dict) -> list[str]:
    """The absolute accuracy bounds a record must meet, as messages for those it misses.

    Every bound is a count of judged pixels that may be wrong (``_count_bound``), so that no
    handful of edge pixels decides a verdict at any image size: pixels whose relative error is
    over the per-pixel threshold (center mode, and area mode at ``AREA_BOUND_SAMPLES`` or more,
    each with its own threshold and fraction); in center mode, pixels seeing another facet,
    groove, height or shadow state, and on a curved surface silhouette-band pixels where one side
    sees the surface and the other not.
    rel_rmse, FLIP and the rest are reported, and regressions of them judged against baselines
    (``groovebench.baselines``); a groove-free surface must in addition match to float precision
    (``parity_rel_rmse``, ``parity_max_abs_of_peak``): it has no edges for pixels to flip on."""
    failures = []
    is_flat = not scene.grooves
    n_px = record.get("judged_pixels")
    if not n_px:
        return ["no judged pixels: the error statistics were not measured"]
    key = "error_pixel_fraction" if record["mode"] == "center" else "area_error_pixel_fraction"
    threshold = record["pixel_error_threshold"]
    if record["mode"] == "center" or (record["samples_reference"] >= AREA_BOUND_SAMPLES[0]
                                      and record["samples_realtime"] >= AREA_BOUND_SAMPLES[1]):
        failures.append(_count_bound(scene, f"pixels_over_threshold (relative error over {threshold:g})",
                                     record["pixels_over_threshold"], n_px, key, agreement=False))
    if record["mode"] == "center":
        for kind in ("facet", "groove", "height", "shadow"):
            value = record.get(f"{kind}_agreement")
            if value is None:
                failures.append(f"{kind}_agreement was not measured (no AOVs from one of the renderers)")
                continue
            failures.append(_count_bound(scene, f"{kind}_agreement = {value:.6g}",
                                         _wrong(value, record["agreement_pixels"]), record["agreement_pixels"],
                                         f"{kind}_agreement", agreement=True))
    band = record.get("silhouette_pixels")
    if record["mode"] == "center" and band and record.get("silhouette_coverage_agreement") is not None:
        value = record["silhouette_coverage_agreement"]
        failures.append(_count_bound(scene, f"silhouette_coverage_agreement = {value:.6g}", _wrong(value, band), band,
                                     "silhouette_coverage_agreement", agreement=True))
    if is_flat and record["mode"] == "center":
        tol = scene.tolerance("parity_rel_rmse")
        if record["rel_rmse"] > tol.value:
            failures.append(f"rel_rmse = {record['rel_rmse']:.6g}, must be <= {tol.value:g} ({tol.reason})")
        tol = scene.tolerance("parity_max_abs_of_peak")
        limit = tol.value * record["reference_peak"]
        if record["max_abs_error"] > limit:
            failures.append(f"max_abs_error = {record['max_abs_error']:.6g}, must be <= {limit:.6g} "
                            f"({tol.value:g} of the reference peak: {tol.reason})")
    return [f for f in failures if f]
