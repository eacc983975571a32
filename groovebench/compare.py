"""One comparison: a scene's view under a light, rendered by a real-time technique and by the
reference, judged (``groovebench.judge``: the record), and written out as images plus the record.

This is the only module that sees both renderers; it hands their ``Frame`` objects to the judge
and the writers of ``reports``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from groovebench import cpu_lock
from groovebench.judge import Judged, Rendered, judge_case, masked
from groovebench.refcache import cached_reference
from metrics.maps import MISMATCH_COLOURS, diff_x16, error_map_rgb, magma_rgb, mismatch_classes_rgb, preview_srgb
from realtime.technique import PreparedScene
from reports.exr import write_exr
from reports._atomic import inside
from reports.images import write_png
from scenes.frames import Frame
from scenes.model import Camera, Light, Scene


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
    #: Time every view at this (width, height) instead of ``timing.timing_size``'s rule (the
    #: speed case's 480x360, other views at their own size): the GPU matrix times its cells at
    #: 1920x1080 while judging them at a size the CPU side of the comparison can afford.
    timing_size: tuple[int, int] | None = None

    def sized(self, scene: Scene) -> Scene:
        """``scene`` at the size compared: its views at ``size`` where it is set. A record's
        ``scene_hash`` is of this scene."""
        return scene if self.size is None else scene.with_resolution(*self.size)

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


def render_case(scene: Scene, prepared: PreparedScene, view: Camera, light: Light, settings: Settings,
                reference: Frame | None = None) -> Rendered:
    """Render the reference (cached, or the one given) and the technique, at ``settings.size``
    where it is set."""
    scene = settings.sized(scene)
    view = scene.view(view.name)
    reference = reference if reference is not None else reference_frame(scene, view, light, settings)
    realtime = prepared.render(view, light, settings.mode, settings.k)
    return Rendered(scene, view, light, reference, realtime)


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
    masked_test, masked_ref = masked(test, ref, mask)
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


