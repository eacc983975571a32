#version 330 core
// The last pass of a deployed deferred frame (realtime/harness.py: Harness.draw of
// DeferredPrograms): the compute pass's linear colour (surface_compute.glsl, DEPLOYED) written to
// the deployed target, whose hardware sRGB-encodes it as it encodes a fragment program's o_colour.
uniform sampler2D u_linear;

layout(location = 0) out vec4 o_colour;

void main() {
    o_colour = texelFetch(u_linear, ivec2(gl_FragCoord.xy), 0);
}
