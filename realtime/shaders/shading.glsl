// The shading contract (docs/shading.md): Lambert + GGX with separable Smith G1 and F = 1.
// Written to match Mitsuba's diffuse + roughconductor term by term, including which directions
// count as below the surface, so a groove-free surface is identical on both sides.
const float PI = 3.14159265358979323846;

struct Material {
    vec3 albedo;
    vec3 specular;
    float roughness;
};

float ggx_d(float cos_m, float alpha) {
    float c2 = cos_m * cos_m;
    float a2 = alpha * alpha;
    float s = (1.0 - c2) / a2 + c2;
    float d = 1.0 / (PI * a2 * s * s);
    return (d * cos_m > 1e-20) ? d : 0.0;
}

float smith_g1(float cos_v, float cos_vm, float alpha) {
    if (cos_vm * cos_v <= 0.0) return 0.0;
    float c2 = cos_v * cos_v;
    float xy_alpha2 = alpha * alpha * max(1.0 - c2, 0.0);
    if (xy_alpha2 == 0.0) return 1.0;
    return 2.0 / (1.0 + sqrt(1.0 + xy_alpha2 / c2));
}

// BSDF times the cosine at the light: what multiplies the light's irradiance term.
vec3 eval_bsdf_cos(Material m, vec3 n, vec3 to_eye, vec3 to_light) {
    float cos_i = dot(n, to_eye);
    float cos_o = dot(n, to_light);
    if (cos_i <= 0.0 || cos_o <= 0.0) return vec3(0.0);
    vec3 value = m.albedo * (cos_o / PI);
    if (any(greaterThan(m.specular, vec3(0.0)))) {
        vec3 h = normalize(to_eye + to_light);
        float cos_h = dot(n, h);
        float d = ggx_d(cos_h, m.roughness);
        float g = smith_g1(cos_i, dot(to_eye, h), m.roughness) * smith_g1(cos_o, dot(to_light, h), m.roughness);
        value += m.specular * (d * g / (4.0 * cos_i));
    }
    return value;
}
