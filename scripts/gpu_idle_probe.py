"""How long a GPU may idle before its first frames slow down (GPU_IDLE_S): the plain and the
groove shader's deployed frame at 1920x1080, timed with no warm-up after idle gaps."""
import statistics, time
from dataclasses import replace
from realtime.gl import create_context
from realtime.techniques import create
from tests.conftest import catalogue_scene

ctx = create_context()
scene = catalogue_scene("v_groove")
view = replace(scene.views[0], resolution=(1920, 1080)); light = scene.lights[0]
for name in ("plain", "grooves"):
    ready = create(name, ctx).prepare(scene)
    h = ready.harness
    fbo = h.framebuffer(1920, 1080, "deployed")
    def frame():
        q = ctx.query(time=True)
        with q:
            ready.draw(view, light, 1920, 1080, fbo)
        return q.elapsed / 1e6
    for _ in range(300): frame()
    print(name, h.renderer)
    for gap in (0.0, 0.5, 1, 2, 5, 10, 20):
        time.sleep(gap)
        ms = [frame() for _ in range(100)]
        print(f"  idle {gap:5.1f} s: first {ms[0]:.3f} ms, median of 1-10 {statistics.median(ms[:10]):.3f}, "
              f"of 50-100 {statistics.median(ms[50:]):.3f}", flush=True)
