// Reading the normal map (realtime/bake.py: bake_levels) at a point, as the technique's `filter`
// parameter says (realtime/bake.py: FILTERS, which gives the reasons): with NORMAL_FILTER_POINT
// defined, level 0's texel whose square holds the point (the only level uploaded); else the mip
// chain filtered trilinearly over the footprint the screen derivatives d_xy give. Shared by
// normal_map, pom and relief. Include after material_map.glsl (texel_of).
uniform sampler2D u_normal_map;  // unit groove-space normals of one pattern tile, RGB16F

vec3 normal_at(vec2 groove_xy, mat2 d_xy) {
#ifdef NORMAL_FILTER_POINT
    return texelFetch(u_normal_map, texel_of(groove_xy, textureSize(u_normal_map, 0)), 0).xyz;
#else
    return textureGrad(u_normal_map, groove_xy, d_xy[0], d_xy[1]).xyz;
#endif
}
