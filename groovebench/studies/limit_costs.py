"""The cost curves behind MAX_CELL_ENTRIES and MAX_TILED_ELEMENTS (docs/scenes.md, "Limits").

One size per process, so the peak resident memory (``ru_maxrss``) is that size's own:

    python -m groovebench.studies.limit_costs pack N_GROOVES GRID_SIDE
    python -m groovebench.studies.limit_costs csg SEGMENTS TILES_N TILES_M

``pack``: v_groove.toml with ``N_GROOVES`` parallel grooves across u on a GRID_SIDE^2 grid, loaded
(the loader's checks, the pre-count included, lifted past the limits), then ``pack_scene``.
``csg``: one zig-zag groove of SEGMENTS segments tiled TILES_N x TILES_M (SEGMENTS x
(n + 2)(m + 2) tiled elements), then ``grooved_mesh``. Prints one JSON line: the counts,
seconds and peak RSS in MiB.
"""

from __future__ import annotations

import json
import resource
import sys
import time
from dataclasses import replace

from groovebench import data_files

#: The catalogue scene every measurement starts from.
V_GROOVE = data_files.catalogue_folder() / "v_groove.toml"


def _peak_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def pack(n_grooves: int, side: int) -> dict:
    from realtime.packing import pack_scene
    from scenes import limits
    from scenes.loader import scene_from_dict
    from scenes.geometry import cell_entry_bound, cell_reach, footprint_corners
    from scenes.geometry import groove_elements
    import tomllib

    import numpy as np

    data = tomllib.loads(V_GROOVE.read_text())
    data["grid"]["resolution"] = [side, side]
    data["grooves"] = [dict(data["grooves"][0], name=f"g{i}", path=[[-0.1, (i + 0.5) / n_grooves], [1.1, (i + 0.5) / n_grooves]])
                       for i in range(n_grooves)]
    import realtime.packing

    limits.MAX_CELL_ENTRIES = realtime.packing.MAX_CELL_ENTRIES = 2**62  # measured past the limit
    start = time.perf_counter()
    scene = scene_from_dict(data, str(V_GROOVE))
    load_s = time.perf_counter() - start
    quads = np.array([footprint_corners(e) for e in groove_elements(scene)])
    entries = cell_entry_bound(scene, quads)
    widened = cell_entry_bound(scene, quads, cell_reach(scene)[..., 1:].max(axis=(0, 1)))
    start = time.perf_counter()
    try:
        packed = pack_scene(scene)
        listed, outcome = int(packed.cell_counts.sum()), "packed"
    except Exception as exc:  # the 64-per-cell check, after the lists are built
        listed, outcome = None, type(exc).__name__
    return {"grooves": n_grooves, "grid": side, "entries_footprints": entries, "entries_widened": widened, "listed": listed, "outcome": outcome,
            "load_s": round(load_s, 2), "pack_s": round(time.perf_counter() - start, 2), "peak_mib": round(_peak_mib())}


def csg(segments: int, n: int, m: int) -> dict:
    from scenes import load_scene
    from scenes.csg import grooved_mesh
    from scenes.model import Path as GroovePath

    scene = load_scene(V_GROOVE)
    # a zig-zag across the tile: segments of 1 / segments in u, +-0.1 in v
    points = tuple((-0.05 + 1.1 * k / segments, 0.5 + (0.1 if k % 2 else -0.1)) for k in range(segments + 1))
    groove = replace(scene.grooves[0], path=GroovePath(points, False))
    scene = replace(scene, grooves=(groove,), surface=replace(scene.surface, tiles=(n, m)))
    copies = (n + 2 if n > 1 else 1) * (m + 2 if m > 1 else 1)
    start = time.perf_counter()
    mesh = grooved_mesh(scene)
    return {"segments": segments, "tiles": [n, m], "tiled_elements": segments * copies, "triangles": len(mesh.faces),
            "csg_s": round(time.perf_counter() - start, 2), "peak_mib": round(_peak_mib())}


def main(argv: list[str]) -> None:
    kind, *numbers = argv
    result = pack(*map(int, numbers)) if kind == "pack" else csg(*map(int, numbers))
    print(json.dumps(result), flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
