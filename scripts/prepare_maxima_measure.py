"""Times one bake of one scene in this process and prints its seconds and the process's peak RSS.

    PYTHONPATH=. python scripts/prepare_maxima_measure.py SCENE STAGE RESOLUTION [EDGE_SAMPLES | MAX_CONE_RATIO]

STAGE: heights, gradient, materials, maps (the height pass's three bakes: heights, normal levels,
materials) or cones (the cone bake alone, on the height map).
"""

import resource
import sys
import time

from realtime.bake import bake_gradient, bake_heights, bake_levels, bake_materials
from realtime.relief import bake_cones
from scenes import load_scene

path, stage, resolution = sys.argv[1], sys.argv[2], int(sys.argv[3])
extra = float(sys.argv[4]) if len(sys.argv) > 4 else None
scene = load_scene(path)
heights = bake_heights(scene, resolution) if stage == "cones" else None
surface = scene.surface
repeat = (surface.tiles[0] > 1 or surface.wraps[0], surface.tiles[1] > 1 or surface.wraps[1])
start = time.perf_counter()
if stage == "heights":
    bake_heights(scene, resolution)
elif stage == "gradient":
    bake_gradient(scene, resolution, int(extra))
elif stage == "maps":
    bake_heights(scene, resolution), bake_levels(scene, resolution, int(extra)), bake_materials(scene, resolution)
elif stage == "materials":
    bake_materials(scene, resolution)
else:
    bake_cones(heights, repeat, extra)
seconds = time.perf_counter() - start
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(f"{path} {stage} {resolution} {extra} {seconds:.2f} s {peak:.0f} MB")
