#version 330 core
// The paper's groove shader per fragment (grooves.glsl), the technique's default pass.
#include "surface_pass.glsl"
#include "grooves.glsl"

void main() {
    GrooveFrame frame = groove_frame();
    if (seen_from_behind(frame)) discard;
    shade_grooves(frame);
}
