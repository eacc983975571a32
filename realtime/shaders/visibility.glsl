// The visibility buffer of a deferred technique (pass=compute; realtime/harness.py:
// VISIBILITY_LAYOUT, Burns & Hunt, "The Visibility Buffer", JCGT 2013): the base surface is
// rasterised once (visibility.frag.glsl) and each pixel's groove frame is stored as the fragment
// stage derived it (exact pixel ray, screen derivatives, interpolated tangents), so that the compute
// stage evaluates the pixel from the very numbers a fragment program would have. A triangle index
// alone (Burns & Hunt's) would leave the compute stage to redo the rasteriser's interpolation,
// which no shader reproduces bit for bit. Four RGBA32F targets, 64 B a pixel:
//   0: base point (world), groove x      1: jacobian column 0, groove y
//   2: jacobian column 1, w = 1: covered  3: jacobian column 2 (k N)
// to_groove and eye_g are recomputed (frame_at), as groove_frame computes them from these.
#ifdef COMPUTE_PASS
layout(rgba32f, binding = 3) readonly uniform image2D u_visibility0;
layout(rgba32f, binding = 4) readonly uniform image2D u_visibility1;
layout(rgba32f, binding = 5) readonly uniform image2D u_visibility2;
layout(rgba32f, binding = 6) readonly uniform image2D u_visibility3;

// False where the surface does not cover the pixel (nothing was rasterised, or it was seen from
// behind and discarded, as a fragment program discards it).
bool read_visibility(ivec2 pixel, out GrooveFrame frame) {
    vec4 a = imageLoad(u_visibility0, pixel), b = imageLoad(u_visibility1, pixel);
    vec4 c = imageLoad(u_visibility2, pixel), d = imageLoad(u_visibility3, pixel);
    mat3 jacobian = mat3(b.xyz, c.xyz, d.xyz);
    frame = frame_at(jacobian, inverse(jacobian), a.xyz, vec2(a.w, b.w));
    return c.w > 0.5;
}
#else
layout(location = 0) out vec4 o_visibility0;
layout(location = 1) out vec4 o_visibility1;
layout(location = 2) out vec4 o_visibility2;
layout(location = 3) out vec4 o_visibility3;

void write_visibility(GrooveFrame frame) {
    o_visibility0 = vec4(frame.base_world, frame.groove_xy.x);
    o_visibility1 = vec4(frame.jacobian[0], frame.groove_xy.y);
    o_visibility2 = vec4(frame.jacobian[1], 1.0);
    o_visibility3 = vec4(frame.jacobian[2], 0.0);
}
#endif
