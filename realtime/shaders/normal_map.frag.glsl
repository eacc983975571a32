#version 330 core
// Normal mapping (realtime/normal_map.py): the base point shaded with the normal map's normal
// there (normal_read.glsl: level 0's texel, or trilinearly filtered). No parallax (the hit is the base point, height 0), no
// occlusion, no cast shadows (the light ray is not marched: only the base surface shadows), the
// material of the material map's texel (nearest, no filtering: indices do not average), groove
// label -1. Needs MATERIALS (define): the scene's number of materials.
#include "shading.glsl"
#include "surface_pass.glsl"
#include "material_map.glsl"
#include "normal_read.glsl"

void main() {
    // The local linearisation every groove-space technique shares (groove_frame), so a normal of
    // groove space maps to world the same way on both.
    GrooveFrame frame = groove_frame();
    mat3 jacobian = frame.jacobian, to_groove = frame.to_groove;
    vec3 base_world = frame.base_world, eye_g = frame.eye_g;
    vec2 groove_xy = frame.groove_xy;
    if (eye_g.z <= 0.0) discard;  // the back of the surface

    // groove_xy is continuous across tile seams (the texture repeats there), so the derivatives
    // that pick the mip level are too.
    vec3 normal_g = normal_at(groove_xy, mat2(dFdx(groove_xy), dFdy(groove_xy)));
    vec3 to_light = u_light_is_point ? u_light_position - base_world : -u_light_direction;
    bool shadowed = (to_groove * to_light).z <= 0.0;
    // a gradient (covector) of groove space: to world by the inverse transpose
    vec3 n = normalize(transpose(to_groove) * normal_g);
    vec3 wi = normalize(u_eye - base_world);
    vec3 wo = normalize(to_light);
    bool lit = !shadowed && dot(n, wo) > 0.0;
    vec3 irradiance = u_light_is_point ? u_light_power / dot(to_light, to_light) : u_light_power;
    vec3 radiance = lit ? eval_bsdf_cos(material_at(groove_xy), n, wi, wo) * irradiance : vec3(0.0);

    write_outputs(radiance, n, lit, base_world, -1);
}
