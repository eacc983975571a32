"""Times relief's cone bake on lipped_deep.toml at 256, 512, 1024 texels (reports/cpu/relief_bake.md):
``PYTHONPATH=. python scripts/relief_bake_time.py`` from the repository root."""
import time
from scenes import load_scene
from realtime.bake import bake_heights
from realtime.relief import bake_cones, search_cones, lowest_heights
scene = load_scene("reports/cpu/relief_bake/lipped_deep.toml")
for n in (256, 512, 1024):
    h = bake_heights(scene, n)
    t = time.perf_counter(); bake_cones(h, (False, False), 8.0); s = time.perf_counter() - t
    _, visits = search_cones(h, (False, False), 8.0, lowest_heights(h, (False, False)))
    print(f"{n}: {s:.2f} s, {visits / n**2:.1f} pairs per texel", flush=True)
