"""Shader A/B: the groove shader compiled from other sources against this tree's, over the same
packing of each scene. A source is a git revision (its ``realtime/shaders``) or a folder of
``.glsl`` files; its shaders must take this tree's defines and uniforms (the packing and the
Python side are this tree's). The deployed programs are timed in interleaved rounds (each round
times every source in turn, after the plain shader), so the ratios are of one run, and each
source's deployed image is compared with this tree's, pixel by pixel: a speed-up that changes
the image is not one. Writes ``shader_ab.json`` and ``shader_ab.md``; progress on stderr.
"""

from __future__ import annotations

import io
import platform
import subprocess
import sys
import tarfile
import time
from dataclasses import dataclass
from pathlib import Path

import moderngl
import numpy as np

from groovebench import data_files
from realtime.gl import check_errors, create_context, program_binary_size
from realtime.groove_shader import PreparedGrooves
from realtime.harness import Harness
from realtime.packing import pack_scene
from realtime.shaders import SHADER_DIR, sources_from
from reports.table import partial_note, write_reports
from scenes.errors import GroovebenchError
from scenes.model import Scene

#: The name of this tree's shaders in the tables: every ratio is against it.
HERE = "here"
_SHADERS_IN_REPO = "realtime/shaders"
#: The checkout whose history a revision's shaders come from; None where groovebench is
#: installed: then only folders of shaders can be sources.
_REPO = data_files.checkout()
#: Names the tables use for other columns: a source so named would take their place.
_RESERVED = (HERE, "plain")
#: The files a folder must hold to build the groove shader (realtime/groove_shader.py).
_REQUIRED = ("grooves.frag.glsl", "surface.vert.glsl", "groove_csg.glsl")


class ShaderSourceSpecError(GroovebenchError, ValueError):
    """A source that cannot be timed: no folder of shaders and no revision of this repository,
    a name the tables already use, or shaders that do not compile over this tree's packing."""


@dataclass(frozen=True)
class ShaderSource:
    """``name``: as given (a revision or a folder); ``folder``: where its ``.glsl`` files are;
    ``commit``: the revision's full hash, or None for a folder."""
    name: str
    folder: Path
    commit: str | None = None


def check_sources(specs: list[str]) -> list[tuple[str, str | None]]:
    """Each spec as a folder of ``.glsl`` files (commit None), or else a git revision of the
    repository this module is in (its full hash), without extracting anything. Raises
    ShaderSourceSpecError naming the spec and what is wrong."""
    checked = []
    for spec in specs:
        if spec in _RESERVED or spec in (name for name, _ in checked):
            raise ShaderSourceSpecError(f"source {spec!r}: " + ("named twice" if spec not in _RESERVED else
                                        f"the tables use that name for {'this tree' if spec == HERE else 'the plain shader'}"))
        folder = Path(spec)
        if folder.is_dir():
            missing = [name for name in _REQUIRED if not (folder / name).is_file()]
            if missing:
                raise ShaderSourceSpecError(f"source {spec!r}: the folder lacks {', '.join(missing)}")
            checked.append((spec, None))
            continue
        if _REPO is None:
            raise ShaderSourceSpecError(f"source {spec!r}: no such folder, and a revision needs a checkout of "
                                        f"groovebench's repository: this groovebench is installed at "
                                        f"{data_files.packages_root()} (a folder of .glsl files still works)")
        commit = _git("rev-parse", "--verify", "--quiet", f"{spec}^{{commit}}")
        if commit is None:
            raise ShaderSourceSpecError(f"source {spec!r}: no such folder, and not a revision of the git "
                                        f"repository at {_REPO}")
        if _git("cat-file", "-e", f"{commit.strip()}:{_SHADERS_IN_REPO}") is None:
            raise ShaderSourceSpecError(f"source {spec!r}: revision {commit.strip()[:12]} has no {_SHADERS_IN_REPO}")
        checked.append((spec, commit.strip()))
    return checked


def extract_sources(checked: list[tuple[str, str | None]], workdir: Path) -> list[ShaderSource]:
    """The sources ``check_sources`` gave, a revision's shaders extracted under ``workdir``."""
    sources = []
    for i, (spec, commit) in enumerate(checked):
        if commit is None:
            sources.append(ShaderSource(spec, Path(spec).resolve()))
            continue
        archive = _git("archive", "--format=tar", commit, _SHADERS_IN_REPO, text=False)
        if archive is None:
            raise ShaderSourceSpecError(f"source {spec!r}: git archive of {commit[:12]}:{_SHADERS_IN_REPO} failed")
        target = workdir / f"source_{i}"
        with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
            tar.extractall(target, filter="data")
        sources.append(ShaderSource(spec, target / _SHADERS_IN_REPO, commit))
    return sources


def _git(*args: str, text: bool = True):
    if _REPO is None:  # installed: no history to ask (and git -C would find whatever repository holds site-packages)
        return None
    try:
        done = subprocess.run(["git", "-C", str(_REPO), *args], capture_output=True, text=text, check=False)
    except FileNotFoundError:
        return None
    return done.stdout if done.returncode == 0 else None


def prepare_sources(scene: Scene, sources: list[ShaderSource], ctx) -> dict[str, PreparedGrooves]:
    """This tree's program (``HERE``) and each source's over one packing of ``scene``."""
    harness = Harness.for_context(ctx)
    packed = pack_scene(scene)
    programs = {HERE: PreparedGrooves(harness, scene, {}, packed)}
    for source in sources:
        try:
            with sources_from(source.folder):
                programs[source.name] = PreparedGrooves(harness, scene, {}, packed)
        except (GroovebenchError, moderngl.Error) as exc:  # a source that does not compile here
            raise ShaderSourceSpecError(f"source {source.name!r} does not build over this tree's packing of "
                                        f"'{scene.name}': {exc}") from exc
    return programs


def time_sources(scene: Scene, programs: dict[str, PreparedGrooves], frames: int, warmup: int,
                 rounds: int) -> list[dict]:
    """One record per view of ``scene`` (first light): the plain frame, each program's deployed
    frame (median over ``rounds`` rounds of ``frames``; each round starts one further along the
    order, so drift favours none), its ratio to this tree's, and the pixels whose deployed colour
    differs from this tree's."""
    harness = programs[HERE].harness
    names = [name for name in programs if name != HERE]
    light = scene.lights[0]
    sizes = program_bytes(harness.ctx, programs)  # the programs are the scene's, whatever the view
    records = []
    for view in scene.views:
        width, height = view.resolution
        draws = {"plain": lambda w, h, fbo: programs[HERE].plain.draw(view, light, w, h, fbo)}
        draws.update({name: (lambda w, h, fbo, p=p: p.draw(view, light, w, h, fbo)) for name, p in programs.items()})
        ms = harness.median_frame_ms(draws, width, height, warmup, frames, rounds, rotate=True)
        check_errors(harness.ctx, f"timing the shader sources on '{scene.name}'")
        here = programs[HERE].render_deployed(view, light)
        differ = {name: int(np.any(programs[name].render_deployed(view, light) != here, axis=-1).sum())
                  for name in names}
        records.append({
            "scene": scene.name, "view": view.name, "light": light.name, "width": width, "height": height,
            "gl_renderer": harness.renderer, "timing_method": harness.timing_method, "frame_timing": "deployed",
            "frames": frames, "warmup": warmup, "rounds": rounds, "plain_ms": ms["plain"],
            "frame_ms": {name: ms[name] for name in programs},
            "ratio_to_here": {name: ms[name] / ms[HERE] for name in names},
            "pixels_differing": differ, "pixels": width * height,
            "program_bytes": sizes,
        })
    return records


def program_bytes(ctx, programs: dict[str, PreparedGrooves]) -> dict[str, int | None]:
    """The size of the driver's binary of each deployed program (realtime.gl.program_binary_size):
    the code each source makes, beside its time."""
    return {name: program_binary_size(ctx, prepared.programs.deployed.program) for name, prepared in programs.items()}


def ab_scene(scene: Scene, sources: list[ShaderSource], frames: int, warmup: int, rounds: int, ctx) -> list[dict]:
    """``prepare_sources`` then ``time_sources`` on one scene."""
    return time_sources(scene, prepare_sources(scene, sources, ctx), frames, warmup, rounds)


def shaders_sha256(folder: Path) -> str:
    """A hash of a folder's ``.glsl`` files, names and bytes: the same for a revision's shaders
    extracted and for a folder copied from them, so a folder timed can be matched to a revision."""
    import hashlib

    digest = hashlib.sha256()
    for path in sorted(Path(folder).glob("*.glsl")):
        digest.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def _here_revision() -> dict:
    """This tree's shaders: HEAD's commit, whether realtime/shaders differs from it, and a hash
    of its files (what was timed, committed or not)."""
    head = _git("rev-parse", "HEAD")
    status = _git("status", "--porcelain", "--", _SHADERS_IN_REPO)
    return {"folder": str(SHADER_DIR), "commit": head.strip() if head else None,
            "uncommitted_changes": None if status is None else bool(status.strip()),
            "sha256": shaders_sha256(SHADER_DIR)}


def run_shader_ab(scenes: list[Scene], checked: list[tuple[str, str | None]], out: Path, size, frames: int, warmup: int, rounds: int,
                  command: str = "") -> Path:
    """A/B of the sources ``check_sources`` gave against this tree's shaders on each of ``scenes``
    at ``size``; returns the Markdown file."""
    import tempfile

    ctx = create_context()
    records = []
    with tempfile.TemporaryDirectory(prefix="groovebench-shader-ab-") as workdir:
        sources = extract_sources(checked, Path(workdir))
        # every source built on every scene before any is timed: one that does not compile on the
        # last scene fails the run in minutes, not after the others' timing
        prepared = []
        for scene in scenes:
            sized = scene.with_resolution(*size)
            prepared.append((sized, prepare_sources(sized, sources, ctx)))
            print(f"built {sized.name} for {len(sources) + 1} shader sources", file=sys.stderr, flush=True)
        meta = {"command": command, "date": time.strftime("%Y-%m-%d %H:%M %Z"),
                "machine": f"{platform.node()} ({platform.machine()})", "here": _here_revision(),
                "sources": [{"name": s.name, "commit": s.commit, "folder": None if s.commit else str(s.folder),
                             "sha256": shaders_sha256(s.folder)} for s in sources], "scenes": len(scenes)}
        out.mkdir(parents=True, exist_ok=True)
        page = out / "shader_ab.md"
        for i, (scene, programs) in enumerate(prepared, 1):
            start = time.perf_counter()
            new = time_sources(scene, programs, frames, warmup, rounds)
            records += new
            for r in new:
                print(f"[{i}/{len(scenes)}] {r['scene']} {r['view']}: here {r['frame_ms'][HERE]:.3f} ms, " +
                      ", ".join(f"{s.name} {r['frame_ms'][s.name]:.3f} ms ({r['ratio_to_here'][s.name]:.3f}x, "
                                f"{r['pixels_differing'][s.name]} px differ)" for s in sources) +
                      f" ({time.perf_counter() - start:.1f} s)", file=sys.stderr, flush=True)
            # after every scene (shader_ab.partial.* until the last), so a run cut short (a lent
            # GPU's time limit) leaves the scenes it did
            stamped = {**meta, "scenes_done": i}
            write_reports(out, {"shader_ab.json": {**stamped, "records": records},
                                page.name: shader_ab_markdown(records, stamped)}, i, len(scenes))
    return page


def shader_ab_markdown(records: list[dict], meta: dict) -> str:
    if not records:
        return "# Shader A/B\n\nNo scene was timed.\n"
    names = [s["name"] for s in meta["sources"]]
    first = records[0]
    lines = [
        "# Shader A/B", "",
        f"- command: `{meta['command']}`",
        f"- date: {meta['date']}; machine: {meta['machine']}",
        *partial_note(meta.get("scenes_done"), meta.get("scenes")),
        f"- GL renderer: {first['gl_renderer']}; timing: {first['timing_method']}, deployed programs (one sRGB8 "
        f"colour target with depth), median of {first['frames']} frames after {first['warmup']} warm-up in "
        f"{first['rounds']} interleaved round(s); image {first['width']}x{first['height']}",
        f"- here: this tree's shaders ({_describe_here(meta['here'])}); against: " + ", ".join(
            f"`{s['name']}` (" + (s["commit"][:12] if s["commit"] else "folder") +
            (f", sha256 {s['sha256'][:12]}" if s.get("sha256") else "") + ")" for s in meta["sources"]),
        "- ratio: the source's frame over this tree's (below 1: the source is faster); px differ: pixels whose "
        "deployed colour is not this tree's (0: the same image)", "",
        "| scene | view | plain ms | here ms | " + " | ".join(f"`{n}` ms | ratio | px differ" for n in names) + " |",
        "|---|---|---:|---:|" + "---:|---:|---:|" * len(names),
    ]
    for r in records:
        cells = [f"{r['frame_ms'][n]:.3f} | {r['ratio_to_here'][n]:.3f} | {r['pixels_differing'][n]}" for n in names]
        lines.append(f"| {r['scene']} | {r['view']} | {r['plain_ms']:.3f} | {r['frame_ms'][HERE]:.3f} | "
                     + " | ".join(cells) + " |")
    lines += ["", "Program binaries: bytes of the driver's binary of each deployed program (glGetProgramBinary; "
              "'-' where the driver offers none), the code each source makes of the same scene.", "",
              "| scene | here | " + " | ".join(f"`{n}`" for n in names) + " |",
              "|---|---:|" + "---:|" * len(names)]
    seen = set()
    for r in records:
        if r["scene"] in seen:
            continue  # one program per scene, whatever the view
        seen.add(r["scene"])
        sizes = r.get("program_bytes", {})
        lines.append(f"| {r['scene']} | " + " | ".join(_or_dash(sizes.get(n)) for n in [HERE, *names]) + " |")
    return "\n".join(lines) + "\n"


def _or_dash(value) -> str:
    return "-" if value is None else f"{value:,}"


def _describe_here(here: dict) -> str:
    if here["commit"] is None:
        return f"{here['folder']}, no git revision, sha256 {here['sha256'][:12]}"
    state = "with uncommitted changes, " if here["uncommitted_changes"] else ""
    return f"{here['commit'][:12]} {state}sha256 {here['sha256'][:12]}"
