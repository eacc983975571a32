// Ray against the grooved solid of one grid cell, by CSG on ray spans (paper 3.3-3.4, Alg. 2-3).
//
// A ray is parametrised by its height: point(t) = (base_xy + t * e_xy, t), so t is both the ray
// parameter and the height h. For every element of the cell and every profile face, the ray's
// span inside that face's piece of the addition A_i = {0 <= h <= profile(d)} or of the subtraction
// S_i = {h >= profile(d)} (internal faces) is an intersection of half-lines, one per linear
// constraint: the face's d range, the two caps, the face's own line. The solid along the ray is
// (Base ∪ A) − S with Base = {t <= 0}; its highest point is the first hit from above. The isolated
// groove of Algorithm 2 is the one-element case of the same computation. The constraint that
// bounds a span is the surface there: its gradient is the normal and its material the material,
// so the facet shaded is always the facet the CSG picked.
//
// Needs: MAX_CELL_ELEMENTS, MAX_PROFILE_POINTS (defines), fetch_data(int), u_grid and
// u_height_band (the scene's lowest and highest groove height, slightly widened).

#define MAX_FACES (MAX_PROFILE_POINTS - 1)
#define MAX_SPANS (MAX_CELL_ELEMENTS * MAX_FACES)
const float BIG = 1e30;

// Spans of additions (material): only their top matters, with the outward normal there.
// Materials are indices, -1 for the base surface's.
float add_lo[MAX_SPANS];
float add_hi[MAX_SPANS];
vec3 add_normal[MAX_SPANS];
int add_groove[MAX_SPANS];
int add_material[MAX_SPANS];
int n_add;
// Spans of subtractions (air): their bottom is where the ray meets material again.
float sub_lo[MAX_SPANS];
float sub_hi[MAX_SPANS];
vec3 sub_normal[MAX_SPANS];
int sub_groove[MAX_SPANS];
int sub_material[MAX_SPANS];
int n_sub;

// Intersect [lo, hi] with {t : g0 + g1 t >= 0}. grad is the constraint's gradient in groove
// space and mat the material of the surface it is; those of the constraint that bounds a span
// are kept, as they are the surface normal and material there.
void clip(float g0, float g1, vec3 grad, int mat, inout float lo, inout float hi, inout vec3 grad_lo,
          inout vec3 grad_hi, inout int mat_lo, inout int mat_hi) {
    if (g1 > 0.0) {
        float t = -g0 / g1;
        if (t > lo) { lo = t; grad_lo = grad; mat_lo = mat; }
    } else if (g1 < 0.0) {
        float t = -g0 / g1;
        if (t < hi) { hi = t; grad_hi = grad; mat_hi = mat; }
    } else if (g0 < 0.0) {
        lo = BIG; hi = -BIG;
    }
}

vec2 profile_point(int first, int j) {
    vec4 texel = fetch_data(first + j / 2);
#ifdef PROFILE_OFFSET
    // A deliberate error (grooves.frag.glsl): every point off the base surface moves in h.
    vec2 p = (j % 2 == 0) ? texel.xy : texel.zw;
    return vec2(p.x, p.y == 0.0 ? 0.0 : p.y + float(PROFILE_OFFSET));
#else
    return (j % 2 == 0) ? texel.xy : texel.zw;
#endif
}

// The material a face is shaded with: its groove's, or -1 (the base surface's) for a face the
// profile marks "surface".
int face_material(int surface_mask, int j, int groove_material) {
    return ((surface_mask >> j) & 1) == 1 ? -1 : groove_material;
}

void collect_spans(uint cell_first, vec2 base_xy, vec2 e_xy) {
    n_add = 0;
    n_sub = 0;
    if (cell_first == 0u) return;
    int cursor = int(cell_first) - 1;
    for (int k = 0; k < MAX_CELL_ELEMENTS; ++k) {
        vec4 line = fetch_data(cursor);
        vec4 cap0 = fetch_data(cursor + 1);
        vec4 cap1 = fetch_data(cursor + 2);
        int points = int(abs(line.w));
        vec4 header = fetch_data(points - 1);
        int n_points = int(abs(header.x));
        int internal_mask = int(header.y);
        // A negative count: the texel before the header holds the faces shaded with the base
        // surface's material (realtime/packing.py).
        int surface_mask = header.x < 0.0 ? int(fetch_data(points - 2).x) : 0;
        int material = int(cap0.w);
        int groove = int(cap1.w);

        float d_b = dot(line.xy, base_xy) + line.z;
        float k_d = dot(line.xy, e_xy);
        // Only heights within the scene's band can hold a candidate surface, so the spans start
        // there; a slightly wider band never binds where a candidate lies.
        float lo = u_height_band.x, hi = u_height_band.y;
        vec3 g_lo = vec3(0.0), g_hi = vec3(0.0);
        int m_lo = material, m_hi = material;
        clip(dot(cap0.xy, base_xy) + cap0.z, dot(cap0.xy, e_xy), vec3(cap0.xy, 0.0), material,
             lo, hi, g_lo, g_hi, m_lo, m_hi);
        clip(dot(cap1.xy, base_xy) + cap1.z, dot(cap1.xy, e_xy), vec3(cap1.xy, 0.0), material,
             lo, hi, g_lo, g_hi, m_lo, m_hi);
        // Skip the element when the ray's stretch within the band passes beside its footprint:
        // most of a dense cell's elements, at the cost of one comparison.
        float d_at_lo = d_b + lo * k_d, d_at_hi = d_b + hi * k_d;
        bool beside = max(d_at_lo, d_at_hi) < header.z || min(d_at_lo, d_at_hi) > header.w;

        if (lo <= hi && !beside) {
            vec2 p0 = profile_point(points, 0);
            vec2 p1 = profile_point(points, 1);
            // The material of the wall at p0.x (and wall1 at p1.x): a vertical face's there,
            // else the groove's (the edge of the internal range). Collinear vertical faces share
            // one (scenes/loader.py). The first point has no face before it.
            int wall0 = material;
            for (int j = 0; j < MAX_FACES; ++j) {
                if (j >= n_points - 1) break;
                vec2 p2 = j + 2 < n_points ? profile_point(points, j + 2) : p1;
                float dd = p1.x - p0.x;
                float dh = p1.y - p0.y;
                int face_mat = face_material(surface_mask, j, material);
                int wall1 = dd == 0.0 ? face_mat
                          : (j + 2 < n_points && p2.x == p1.x) ? face_material(surface_mask, j + 1, material)
                          : material;
                // Vertical faces have no span of their own: the neighbouring faces' d limits
                // are the wall, with the wall's normal and material.
                if (dd > 0.0) {
                    float f_lo = lo, f_hi = hi;
                    vec3 fg_lo = g_lo, fg_hi = g_hi;
                    int fm_lo = m_lo, fm_hi = m_hi;
                    clip(d_b - p0.x, k_d, vec3(line.xy, 0.0), wall0, f_lo, f_hi, fg_lo, fg_hi, fm_lo, fm_hi);
                    clip(p1.x - d_b, -k_d, vec3(-line.xy, 0.0), wall1, f_lo, f_hi, fg_lo, fg_hi, fm_lo, fm_hi);
                    if (f_lo <= f_hi) {
                        // above(t) >= 0 where the ray is above the face's line.
                        float above0 = -dh * (d_b - p0.x) - dd * p0.y;
                        float above1 = dd - dh * k_d;
                        vec3 above_grad = vec3(-dh * line.xy, dd);
                        if (((internal_mask >> j) & 1) == 1) {
                            float s_lo = f_lo, s_hi = f_hi;
                            vec3 sg_lo = fg_lo, sg_hi = fg_hi;
                            int sm_lo = fm_lo, sm_hi = fm_hi;
                            clip(above0, above1, above_grad, face_mat, s_lo, s_hi, sg_lo, sg_hi, sm_lo, sm_hi);
                            if (s_lo <= s_hi) {
                                sub_lo[n_sub] = s_lo;
                                sub_hi[n_sub] = s_hi;
                                sub_normal[n_sub] = sg_lo;
                                sub_groove[n_sub] = groove;
                                sub_material[n_sub] = sm_lo;
                                ++n_sub;
                            }
                        }
                        if (max(p0.y, p1.y) > 0.0) {
                            float a_lo = f_lo, a_hi = f_hi;
                            vec3 ag_lo = fg_lo, ag_hi = fg_hi;
                            int am_lo = fm_lo, am_hi = fm_hi;
                            clip(-above0, -above1, -above_grad, face_mat, a_lo, a_hi, ag_lo, ag_hi, am_lo, am_hi);
                            // h >= 0 bounds the span's bottom, never its top: its material is moot.
                            clip(0.0, 1.0, vec3(0.0, 0.0, 1.0), -1, a_lo, a_hi, ag_lo, ag_hi, am_lo, am_hi);
                            if (a_lo <= a_hi) {
                                add_lo[n_add] = a_lo;
                                add_hi[n_add] = a_hi;
                                add_normal[n_add] = -ag_hi;
                                add_groove[n_add] = groove;
                                add_material[n_add] = am_hi;
                                ++n_add;
                            }
                        }
                    }
                }
                p0 = p1;
                p1 = p2;
                wall0 = wall1;
            }
        }
        if (line.w > 0.0) break;
        cursor += 3;
    }
}

bool in_material(float t, float eps) {
    if (t <= eps) return true;
    for (int i = 0; i < n_add; ++i)
        if (add_lo[i] - eps <= t && t <= add_hi[i] + eps) return true;
    return false;
}

bool removed(float t, float eps) {
    for (int i = 0; i < n_sub; ++i)
        if (sub_lo[i] < t - eps && t <= sub_hi[i] + eps) return true;
    return false;
}

struct SurfaceHit {
    float t;
    vec3 normal;    // groove space, not normalised
    int groove;     // -1 for the base surface
    int material;   // -1 for the base surface's material
};

// Highest point of the solid along the collected ray. Candidates are visited subtractions
// first, then the base, then additions, and a later one must be higher by more than eps: that
// is the tie rule of DESIGN.md (subtraction beats addition, base beats additions, lowest groove
// index first, as cells list their elements in groove order).
SurfaceHit top_of_solid(float eps) {
    SurfaceHit best = SurfaceHit(-BIG, vec3(0.0, 0.0, 1.0), -1, -1);
    for (int i = 0; i < n_sub; ++i) {
        float t = sub_lo[i];
        if (t > best.t + eps && in_material(t, eps) && !removed(t, eps))
            best = SurfaceHit(t, sub_normal[i], sub_groove[i], sub_material[i]);
    }
    if (0.0 > best.t + eps && !removed(0.0, eps))
        best = SurfaceHit(0.0, vec3(0.0, 0.0, 1.0), -1, -1);
    for (int i = 0; i < n_add; ++i) {
        float t = add_hi[i];
        if (t > best.t + eps && !removed(t, eps))
            best = SurfaceHit(t, add_normal[i], add_groove[i], add_material[i]);
    }
    return best;
}
