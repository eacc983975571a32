"""``groovebench fuzz``, its loader part: feed the scene loader thousands of mutated scene files and
count what breaks.

Each file is a catalogue or paper scene mutated at one of three levels (``FAMILIES``): its bytes
(flips, insertions, deletions, truncation), its parsed tree (a value deleted, swapped for another
type, a huge or non-finite number, a hostile name, a long list, deep nesting, a duplicated entry;
written back as TOML), or its text (nesting thousands deep, integers of hundreds or thousands of
digits, bytes that are not UTF-8). A few special files follow (a directory, a FIFO, /dev/zero, a
mesh that is an archive). Every file is loaded by ``scenes.loader.load_scene`` in one of at most
two worker processes under an address-space limit, with a timeout:

* accepted: it loaded; rejected: a ``GroovebenchError`` (the loader's ``FILE: FIELD: PROBLEM``);
* crash: any other exception, or the worker died (a signal, the memory limit);
* hang: no answer within the timeout (the worker is killed and replaced).

A sample of the accepted files made from the plane catalogue is then rendered at a small size by
both renderers (the realtime shader and the Mitsuba reference) in a worker of its own, and each
image is checked to be finite. ``fuzz_page`` gives the page's loader part (the command, the
counts and the peak memory: the largest resident set of any worker). The command
(``groovebench.studies.fuzz_cli``) runs this, then the commands themselves in subprocesses on
damaged inputs, and writes the page (``reports/cpu/fuzz.md`` by default).
"""

from __future__ import annotations

import json
import math
import os
import random
import select
import shutil
import subprocess
import sys
import tempfile
import time
import tomllib
import zipfile
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from groovebench import data_files

SEED_FOLDERS = (data_files.catalogue_folder(), data_files.paper_folder())
_CHECKOUT = data_files.checkout()
#: The committed report in a checkout; installed, a folder of the working directory as the other
#: commands' outputs are (never site-packages).
DEFAULT_OUT = _CHECKOUT / "reports" / "cpu" / "fuzz.md" if _CHECKOUT is not None else Path("out/fuzz/fuzz.md")
FAMILIES = ("bytes", "tree", "text")
FAMILY_WEIGHTS = (0.25, 0.6, 0.15)

#: Values a tree mutation puts in place of a node: every type TOML has, numbers past every limit,
#: non-finite floats, names that are not safe, long and deeply nested lists.
HOSTILE_VALUES = [
    "", "x", "../../etc/passwd", "a\0b", "a/b", "\u00e9" * 300, "x" * 300, ".hidden", "CON",
    True, False, 0, -1, 1, 2, 7, 2**31, 2**63, 10**400, -(10**400), 100_000, 1_000_000,
    0.0, -0.0, 1e-300, 5e-324, 1e300, -1e308, 1e18, 1e30, 1e6, float("nan"), float("inf"), float("-inf"),
    [], {}, [1, 2], [1e300, 1e300], [0.5, 0.5, 0.5], {"a": 1}, [[0.0, 0.0]] * 3, ["x"],
]


def to_toml(data: dict) -> str:
    """``data`` as TOML, one ``"key" = inline value`` line per top-level key (round-trips
    through ``tomllib`` for any tree of TOML types, NaN and infinities included)."""
    return "".join(f"{json.dumps(k)} = {_inline(v)}\n" for k, v in data.items())


def _inline(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)  # JSON's escapes are TOML's
    if isinstance(value, list):
        return "[" + ", ".join(_inline(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {_inline(v)}" for k, v in value.items()) + "}"
    raise TypeError(f"not a TOML value: {type(value).__name__}")


def _nodes(data) -> list[tuple]:
    """Paths (tuples of keys and indices) to every node under ``data``, iteratively."""
    out, stack = [], [()]
    while stack:
        path = stack.pop()
        node = _get(data, path)
        if path:
            out.append(path)
        if isinstance(node, dict):
            stack.extend(path + (k,) for k in node)
        elif isinstance(node, list):
            stack.extend(path + (i,) for i in range(len(node)))
    return out


def _get(data, path):
    for key in path:
        data = data[key]
    return data


def _copy(value):
    """A deep copy without recursion limits mattering (trees here are shallow: < 10 levels)."""
    if isinstance(value, dict):
        return {k: _copy(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_copy(v) for v in value]
    return value


def _mutate_tree(rng: random.Random, data: dict) -> dict:
    data = _copy(data)
    for _ in range(rng.choice((1, 1, 1, 2, 3))):
        nodes = _nodes(data)
        path = rng.choice(nodes)
        parent, key = _get(data, path[:-1]), path[-1]
        op = rng.choice(("delete", "unknown-key", "hostile", "hostile", "hostile", "scale", "duplicate",
                         "swap", "long-list", "deep", "rename"))
        if op == "delete":
            del parent[key]
        elif op == "unknown-key" and isinstance(parent, dict):
            parent[rng.choice(("colour", "resolutionn", "x" * 100, "\u00e9"))] = rng.choice(HOSTILE_VALUES)
        elif op == "scale" and isinstance(parent[key], (int, float)) and not isinstance(parent[key], bool):
            factor = rng.choice((1e6, 1e30, 1e300, -1.0, 0.0, 1e-30, 10))
            value = parent[key] * factor
            parent[key] = int(value) if isinstance(parent[key], int) and math.isfinite(value) else value
        elif op == "duplicate" and isinstance(parent, list):
            parent.insert(key, _copy(parent[key]))
        elif op == "swap":
            other = rng.choice(nodes)
            if other[:len(path)] != path and path[:len(other)] != other:  # neither inside the other
                o_parent = _get(data, other[:-1])
                parent[key], o_parent[other[-1]] = o_parent[other[-1]], parent[key]
        elif op == "long-list":
            n = rng.choice((100, 1000, 3000, 10000))
            parent[key] = [[rng.uniform(-0.2, 1.2), rng.uniform(-0.2, 1.2)] for _ in range(n)]
        elif op == "deep":
            value = parent[key]
            for _ in range(rng.choice((10, 40, 120))):  # deeper is the text family's (the writer recurses)
                value = [value]
            parent[key] = value
        elif op == "rename" and isinstance(parent, dict):
            parent[rng.choice(("../x", "a b", "x" * 300, "a\0b", "\u00e9t\u00e9", "CON", "-x"))] = parent.pop(key)
        else:
            parent[key] = _copy(rng.choice(HOSTILE_VALUES))
    return data


def _mutate_bytes(rng: random.Random, raw: bytes) -> bytes:
    b = bytearray(raw)
    for _ in range(rng.randint(1, 8)):
        if not b:
            break
        i = rng.randrange(len(b))
        op = rng.choice(("flip", "insert", "delete", "duplicate", "truncate", "byte"))
        if op == "flip":
            b[i] ^= 1 << rng.randrange(8)
        elif op == "insert":
            b[i:i] = rng.choice((b"[", b"]", b"{", b"}", b"=", b'"', b"\n", b"\\", b"\x00", b"\xff", b"9" * 40, b"e999"))
        elif op == "delete":
            del b[i:i + rng.randint(1, 16)]
        elif op == "duplicate":
            j = min(len(b), i + rng.randint(1, 200))
            b[j:j] = b[i:j]
        elif op == "truncate":
            del b[i:]
        else:
            b[i] = rng.randrange(256)
    return bytes(b)


def _mutate_text(rng: random.Random, raw: bytes) -> bytes:
    text = raw.decode()
    op = rng.choice(("nest", "digits", "digits-4301", "not-utf8", "bom", "crlf", "nul"))
    if op == "nest":
        n = rng.choice((33, 100, 1000, 5000, 50000))
        return (f"x = {'[' * n}{']' * n}\n").encode() + raw
    if op in ("digits", "digits-4301"):
        keys = [k for k in ("fov_deg = ", "roughness = ", "max_angle_deg = ", "height_scale = ") if k in text]
        if not keys:
            return raw + b"\nfov_deg = 1" + b"0" * 400
        key = rng.choice(keys)
        digits = "1" + "0" * (4300 if op == "digits-4301" else rng.choice((20, 400, 4000)))
        start = text.index(key) + len(key)
        end = text.index("\n", start)
        return (text[:start] + digits + text[end:]).encode()
    if op == "not-utf8":
        i = rng.randrange(len(raw))
        return raw[:i] + rng.choice((b"\xff", b"\xe9", b"\xc3\x28", b"\xed\xa0\x80")) + raw[i:]
    if op == "bom":
        return b"\xef\xbb\xbf" + raw
    if op == "crlf":
        return raw.replace(b"\n", b"\r\n")
    i = rng.randrange(len(raw))
    return raw[:i] + b"\x00" + raw[i:]


@dataclass
class Case:
    """One fuzz input: where it was written, its family and the seed scene it came from."""

    path: str
    family: str
    seed: str


def mutate(rng: random.Random, raw: bytes, data: dict) -> tuple[str, bytes]:
    """One mutation of a seed scene (its bytes ``raw``, parsed as ``data``): its family, drawn by
    ``FAMILY_WEIGHTS``, and the mutated file's bytes."""
    family = rng.choices(FAMILIES, FAMILY_WEIGHTS)[0]
    if family == "bytes":
        return family, _mutate_bytes(rng, raw)
    if family == "tree":
        return family, to_toml(_mutate_tree(rng, data)).encode()
    return family, _mutate_text(rng, raw)


def generate(folder: Path, n_files: int, seed: int) -> list[Case]:
    """Write ``n_files`` mutated scene files (and the seeds' mesh files beside them) under ``folder``."""
    seeds = sorted(p for f in SEED_FOLDERS for p in f.glob("*.toml"))
    for f in SEED_FOLDERS:
        for mesh in f.glob("*.obj"):
            shutil.copy(mesh, folder / mesh.name)  # a paper scene's mesh, relative to the scene
    parsed = {}
    for p in seeds:
        raw = p.read_bytes()
        parsed[p] = (raw, tomllib.loads(raw.decode()))
    rng = random.Random(seed)
    cases = []
    for i in range(n_files):
        p = seeds[i % len(seeds)]
        raw, data = parsed[p]
        family, out = mutate(rng, raw, data)
        path = folder / f"{i:05d}_{p.stem}.toml"
        path.write_bytes(out)
        cases.append(Case(str(path), family, p.stem))
    return cases + _special_cases(folder)


def _special_cases(folder: Path) -> list[Case]:
    special = folder / "special"
    special.mkdir()
    (special / "a_directory.toml").mkdir()
    os.mkfifo(special / "fifo.toml")
    (special / "dev_zero.toml").symlink_to("/dev/zero")
    house = (SEED_FOLDERS[1] / "fig11_house.toml").read_text()
    with zipfile.ZipFile(special / "walls.zip", "w") as archive:  # trimesh would unpack it
        archive.write(SEED_FOLDERS[1] / "house_walls.obj", "house_walls.obj")
    (special / "mesh_zip.toml").write_text(house.replace('"house_walls.obj"', '"walls.zip"'))
    (special / "mesh_absolute.toml").write_text(house.replace('"house_walls.obj"', '"/etc/passwd"'))
    (special / "mesh_dotdot.toml").write_text(house.replace('"house_walls.obj"', '"../house_walls.obj"'))
    (special / "mesh_long_name.toml").write_text(house.replace('"house_walls.obj"', '"' + "x" * 300 + '.obj"'))
    os.mkfifo(special / "mesh_fifo.obj")
    (special / "mesh_is_fifo.toml").write_text(house.replace('"house_walls.obj"', '"mesh_fifo.obj"'))
    paths = ["/dev/zero", str(special / "a_directory.toml"), str(special / "fifo.toml"), str(special / "dev_zero.toml"),
             str(special / ("x" * 300 + ".toml")), str(special / "missing.toml")]
    paths += [str(special / f"{n}.toml") for n in ("mesh_zip", "mesh_absolute", "mesh_dotdot", "mesh_long_name",
                                                   "mesh_is_fifo")]
    return [Case(p, "special", Path(p).name[:40]) for p in paths]


# -- the workers -----------------------------------------------------------------------------

def _serve(memory_bytes: int) -> None:
    """A load worker: read job lines (JSON ``{"path": ...}``) from stdin, answer one JSON line each."""
    import resource

    if memory_bytes:
        resource.setrlimit(resource.RLIMIT_AS, (memory_bytes, memory_bytes))
    import trimesh  # noqa: F401  (imported before the first job, so no job pays for it)

    from scenes.errors import GroovebenchError
    from scenes.loader import load_scene

    for line in sys.stdin:
        job = json.loads(line)
        start = time.perf_counter()
        try:
            load_scene(job["path"])
            out = {"outcome": "accepted"}
        except GroovebenchError as exc:
            out = {"outcome": "rejected", "error": type(exc).__name__, "field": getattr(exc, "field", "")}
        except Exception as exc:  # noqa: BLE001 -- counting these is the point
            out = {"outcome": "crash", "error": f"{type(exc).__name__}: {str(exc)[:300]}"}
        out["s"] = time.perf_counter() - start
        out["maxrss_kb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        print(json.dumps(out), flush=True)


def _serve_renders(width: int, height: int) -> None:
    """A render worker: each job's scene at ``width x height``, its first view and light, by the
    realtime shader and the Mitsuba reference; answers whether both images are finite."""
    import resource

    import numpy as np

    from realtime.groove_shader import GrooveShader
    from reference.render import render_center
    from scenes.errors import GroovebenchError
    from scenes.loader import load_scene

    shader = GrooveShader()
    for line in sys.stdin:
        job = json.loads(line)
        start = time.perf_counter()
        try:
            scene = load_scene(job["path"]).with_resolution(width, height)
            view, light = scene.views[0], scene.lights[0]
            realtime = shader.prepare(scene).render(view, light).radiance
            reference = render_center(scene, view, light).radiance
            finite = bool(np.isfinite(realtime).all() and np.isfinite(reference).all())
            out = {"outcome": "finite" if finite else "not finite"}
        except GroovebenchError as exc:
            out = {"outcome": "error", "error": f"{type(exc).__name__}: {str(exc)[:300]}"}
        except Exception as exc:  # noqa: BLE001
            out = {"outcome": "crash", "error": f"{type(exc).__name__}: {str(exc)[:300]}"}
        out["s"] = time.perf_counter() - start
        out["maxrss_kb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        print(json.dumps(out), flush=True)


class _Worker:
    def __init__(self, code: str):
        # the worker imports the code this process runs, installed or in a checkout
        root = data_files.packages_root()
        env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1",
                   PYTHONPATH=os.pathsep.join([str(root)] + [p for p in [os.environ.get("PYTHONPATH")] if p]))
        self.code = code
        self.proc = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.DEVNULL, env=env, cwd=root)
        self.maxrss_kb = 0

    def ask(self, path: str, timeout: float) -> dict:
        """The worker's answer for ``path``; a hang or a death is an answer too (and the worker
        is replaced)."""
        try:
            self.proc.stdin.write((json.dumps({"path": path}) + "\n").encode())
            self.proc.stdin.flush()
        except BrokenPipeError:
            return self._died()
        ready, _, _ = select.select([self.proc.stdout], [], [], timeout)
        if not ready:
            self.proc.kill()
            self.proc.wait()
            self._restart()
            return {"outcome": "hang", "s": timeout}
        line = self.proc.stdout.readline()
        if not line:
            return self._died()
        out = json.loads(line)
        self.maxrss_kb = max(self.maxrss_kb, out["maxrss_kb"])
        return out

    def _died(self) -> dict:
        code = self.proc.wait()
        self._restart()
        return {"outcome": "crash", "error": f"the worker died (exit status {code})", "s": 0.0}

    def _restart(self):
        old = self.maxrss_kb
        self.__init__(self.code)
        self.maxrss_kb = old

    def close(self):
        if self.proc.poll() is None:
            self.proc.stdin.close()
            try:
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


@dataclass
class FuzzResult:
    """What a run found: one answer per case, the render sample's answers, the workers' peaks."""

    cases: list[Case]
    answers: list[dict]
    renders: list[tuple[Case, dict]] = field(default_factory=list)
    load_maxrss_kb: int = 0
    render_maxrss_kb: int = 0
    wall_s: float = 0.0


def run_fuzz(n_files: int, seed: int = 0, workers: int = 2, timeout_s: float = 20.0, memory_mb: int = 2048,
             n_render: int = 10, size: tuple[int, int] = (32, 24), render_timeout_s: float = 300.0,
             progress=None) -> FuzzResult:
    """Generate ``n_files`` mutated scenes (plus the special files), load each, render a sample."""
    import threading

    if not 1 <= workers <= 2:
        raise ValueError(f"workers must be 1 or 2 (the machine is shared), got {workers}")
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="groovebench-fuzz-") as tmp:
        cases = generate(Path(tmp), n_files, seed)
        answers: list[dict | None] = [None] * len(cases)
        jobs = iter(range(len(cases)))
        lock = threading.Lock()
        pool = [_Worker(f"from groovebench.studies.fuzz import _serve; _serve({memory_mb * 2**20})") for _ in range(workers)]

        def drain(worker: _Worker):
            while True:
                with lock:
                    i = next(jobs, None)
                if i is None:
                    return
                answers[i] = worker.ask(cases[i].path, timeout_s)
                if progress and (i + 1) % 500 == 0:
                    progress(i + 1, len(cases))

        threads = [threading.Thread(target=drain, args=(w,)) for w in pool]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        for w in pool:
            w.close()
        load_maxrss = max(w.maxrss_kb for w in pool)

        # The render sample: accepted files made from the plane catalogue (the paper's scenes
        # take minutes of CSG each), drawn with the run's seed.
        accepted = [c for c, a in zip(cases, answers) if a["outcome"] == "accepted" and c.family != "special"
                    and (SEED_FOLDERS[0] / f"{c.seed}.toml").exists()]
        sample = random.Random(seed).sample(accepted, min(n_render, len(accepted)))
        renders, render_maxrss = [], 0
        if sample:
            renderer = _Worker(f"from groovebench.studies.fuzz import _serve_renders; _serve_renders({size[0]}, {size[1]})")
            for c in sample:
                renders.append((c, renderer.ask(c.path, render_timeout_s)))
            renderer.close()
            render_maxrss = renderer.maxrss_kb
    return FuzzResult(cases, answers, renders, load_maxrss, render_maxrss, time.perf_counter() - start)


def fuzz_page(result: FuzzResult, command: str, settings: dict) -> str:
    """The Markdown page of a run: command, counts, peak memory, what the crashes and hangs were."""
    outcome = Counter(a["outcome"] for a in result.answers)
    mutated = [(c, a) for c, a in zip(result.cases, result.answers) if c.family != "special"]
    special = [(c, a) for c, a in zip(result.cases, result.answers) if c.family == "special"]
    slowest = max(zip(result.cases, result.answers), key=lambda ca: ca[1]["s"])
    lines = [
        "# Fuzz (CPU): the scene loader and the command line",
        "",
        f"Command: `{command}`",
        "",
        "## Scene loader",
        "",
        f"{len(mutated):,} mutated scene files (from the {len({c.seed for c, _ in mutated})} catalogue and paper "
        f"scenes, seed {settings['seed']}) and {len(special)} special files, each loaded by "
        f"`scenes.loader.load_scene` in one of {settings['workers']} worker processes limited to "
        f"{settings['memory_mb']:,} MiB of address space, with a {settings['timeout_s']:g} s timeout. "
        f"Wall time {result.wall_s:.0f} s. How the files are made and what each outcome means: "
        "`groovebench/studies/fuzz.py`.",
        "",
        "| outcome | files |",
        "|---|---:|",
        f"| accepted | {outcome['accepted']:,} |",
        f"| rejected (a `GroovebenchError`: `FILE: FIELD: PROBLEM`) | {outcome['rejected']:,} |",
        f"| **crashes** (any other exception, or the worker died) | **{outcome['crash']:,}** |",
        f"| **hangs** (no answer in {settings['timeout_s']:g} s) | **{outcome['hang']:,}** |",
        "",
        f"Peak memory: {result.load_maxrss_kb / 1024:.0f} MiB resident in a load worker (the largest of any "
        f"worker over the run, Python and numpy and trimesh included); slowest load {slowest[1]['s']:.2f} s "
        f"(`{Path(slowest[0].path).name[:60]}`, {slowest[1]['outcome']}).",
        "",
        "| family | files | accepted | rejected | crashes | hangs |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for family in FAMILIES + ("special",):
        rows = [a for c, a in zip(result.cases, result.answers) if c.family == family]
        n = Counter(a["outcome"] for a in rows)
        lines.append(f"| {family} | {len(rows):,} | {n['accepted']:,} | {n['rejected']:,} | {n['crash']:,} | {n['hang']:,} |")
    errors = Counter(a.get("error", "") for a in result.answers if a["outcome"] == "rejected")
    lines += ["", "Rejections by error class: " + ", ".join(f"{k} {v:,}" for k, v in errors.most_common()) + ".", ""]
    fields = Counter(_field_head(a.get("field", "")) for a in result.answers if a["outcome"] == "rejected")
    lines += ["The fields named most often (indices dropped):", "", "| field | rejections |", "|---|---:|"]
    lines += [f"| `{f}` | {n:,} |" for f, n in fields.most_common(15)]
    lines += ["", "Special files:", "", "| file | outcome | field |", "|---|---|---|"]
    lines += [f"| `{c.seed}` | {a['outcome']} | `{a.get('field', a.get('error', ''))[:80]}` |" for c, a in special]
    bad = [(c, a) for c, a in zip(result.cases, result.answers) if a["outcome"] in ("crash", "hang")]
    if bad:
        kinds = Counter(a.get("error", "hang").split(":")[0] for _, a in bad)
        lines += ["", "Crashes and hangs by exception: " + ", ".join(f"{k} {v:,}" for k, v in kinds.most_common()) + "."]
        lines += ["", "Crashes and hangs (the first 50):", ""]
        lines += [f"- `{Path(c.path).name}` ({c.family}): {a['outcome']} {a.get('error', '')}" for c, a in bad[:50]]
    lines += ["", "## Render sample", "",
              f"{len(result.renders)} accepted files made from `scenes/catalogue/` (planes; the paper's scenes "
              f"need minutes of CSG each), drawn at random, rendered at {settings['size'][0]}x{settings['size'][1]} "
              f"by the realtime shader and the Mitsuba reference (first view, first light); peak memory "
              f"{result.render_maxrss_kb / 1024:.0f} MiB resident.", "",
              "| file | outcome | s |", "|---|---|---:|"]
    lines += [f"| `{Path(c.path).name}` | {a['outcome']}{': ' + a['error'] if a.get('error') else ''} | {a['s']:.1f} |"
              for c, a in result.renders]
    return "\n".join(lines) + "\n"


def _field_head(field: str) -> str:
    import re

    return re.sub(r"\[\d+\]", "[i]", field)[:60]
