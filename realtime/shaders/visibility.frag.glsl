#version 330 core
// The first pass of a deferred technique (pass=compute): the base surface rasterised into the
// visibility buffer (visibility.glsl), each pixel's groove frame as a fragment program derives it,
// discarded where a fragment program discards it.
#define VISIBILITY_PASS 1
#include "surface_pass.glsl"

void main() {
    GrooveFrame frame = groove_frame();
    if (seen_from_behind(frame)) discard;
    write_visibility(frame);
}
