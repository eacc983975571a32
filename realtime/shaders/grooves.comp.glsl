#version 430
// The paper's groove shader over the screen (grooves:pass=compute): the second pass of the
// deferred variant, after the base surface was rasterised into the visibility buffer
// (visibility.frag.glsl). The same shade_grooves as the fragment program (grooves.glsl).
#include "surface_compute.glsl"
#include "grooves.glsl"

void main() {
    ivec2 pixel = compute_pixel();
    if (pixel.x < 0) return;
    GrooveFrame frame;
    if (read_visibility(pixel, frame)) {
        shade_grooves(frame);
    } else {
        write_background();
    }
}
