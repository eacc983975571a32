#version 330 core
// Normal mapping (realtime/normal_map.py): the base point shaded with the mipmapped normal map's
// trilinearly filtered normal. No parallax (the hit is the rasterised base point, height 0), no
// occlusion, no cast shadows (the light ray is not marched: only the base surface shadows), the
// base surface's material everywhere, groove label -1.
#include "shading.glsl"

uniform sampler2D u_normal_map;  // unit groove-space normals of one pattern tile, RGB16F, mipmapped
uniform ivec2 u_tiles;           // the pattern repeats u_tiles times over the surface's uv
uniform float u_height_scale;
uniform vec3 u_eye;
uniform bool u_light_is_point;
uniform vec3 u_light_position;   // point light, world
uniform vec3 u_light_direction;  // directional light: direction of travel, world
uniform vec3 u_light_power;      // intensity (point) or irradiance (directional), RGB
uniform vec3 u_albedo;           // the base surface's material
uniform vec3 u_specular;
uniform float u_roughness;

in vec3 v_world;
in vec2 v_uv;
in vec3 v_dpdu;
in vec3 v_dpdv;
in vec3 v_normal;

layout(location = 0) out vec4 o_radiance;  // linear RGB; a = 1 where the surface is seen
layout(location = 1) out vec4 o_normal;    // unit world normal of the visible facet; w = lit
layout(location = 2) out vec4 o_position;  // world point seen; w = groove index + 1 (0: base)

void main() {
    // The same local linearisation as the paper's shader (grooves.frag.glsl), so a normal of
    // groove space maps to world the same way on both.
    vec2 groove_xy = v_uv * vec2(u_tiles);
    mat3 jacobian = mat3(v_dpdu / float(u_tiles.x), v_dpdv / float(u_tiles.y), u_height_scale * normalize(v_normal));
    mat3 to_groove = inverse(jacobian);
    vec3 eye_g = to_groove * (u_eye - v_world);
    if (eye_g.z <= 0.0) discard;  // the back of the surface

    // groove_xy is continuous across tile seams (the texture repeats there), so the derivatives
    // that pick the mip level are too.
    vec3 normal_g = texture(u_normal_map, groove_xy).xyz;
    vec3 to_light = u_light_is_point ? u_light_position - v_world : -u_light_direction;
    bool shadowed = (to_groove * to_light).z <= 0.0;
    // a gradient (covector) of groove space: to world by the inverse transpose
    vec3 n = normalize(transpose(to_groove) * normal_g);
    vec3 wi = normalize(u_eye - v_world);
    vec3 wo = normalize(to_light);
    bool lit = !shadowed && dot(n, wo) > 0.0;
    vec3 irradiance = u_light_is_point ? u_light_power / dot(to_light, to_light) : u_light_power;
    vec3 radiance = lit ? eval_bsdf_cos(Material(u_albedo, u_specular, u_roughness), n, wi, wo) * irradiance : vec3(0.0);

    o_radiance = vec4(radiance, 1.0);
    o_normal = vec4(n, lit ? 1.0 : 0.0);
    o_position = vec4(v_world, 0.0);
}
