// The exact base surface where the rasterised tessellation is only its proxy (EXACT_BASE, with
// BASE_SPHERE or BASE_CYLINDER; scenes.parametric.ExactBase, realtime/harness.py). A chord of the
// tessellation lies up to its sagitta inside the surface and its interpolated uv is not the uv of
// its point, so the pixel's ray is met with the surface itself and the point's uv and frame are
// taken in closed form (the formulas of scenes/surfaces.py's frame). Needs `uniform vec3 u_eye`.
uniform vec3 u_base_center;   // the sphere's centre; the cylinder's axis at its v = 0 end
uniform float u_base_radius;
uniform float u_base_length;  // the cylinder's length along +z (unused on a sphere)

const float BASE_TWO_PI = 6.283185307179586;
const float BASE_PI = 3.141592653589793;

struct BasePoint {
    vec3 point;    // world
    vec2 uv;       // surface coordinates in [0, 1]^2
    vec3 dpdu;     // dP/du, dP/dv (world)
    vec3 dpdv;
    vec3 normal;   // unit N
};

// The smaller root of a s^2 + 2 b s + c = 0 (-b - sqrt(b^2 - a c)) / a, the ray's entry, written
// so that no two nearly equal numbers are subtracted: from a start a few micrometres off the
// surface c is tiny and -b - sqrt(...) would cancel to noise (float32 keeps 7 digits of |b|).
// A ray that misses the surface is no pixel of it.
float entry(float a, float b, float c) {
    float disc = b * b - a * c;
    if (a <= 0.0 || disc < 0.0) discard;
    float root = sqrt(disc);
    return b <= 0.0 ? c / (root - b) : -(b + root) / a;
}

// u of a unit direction's xy (longitude from +x towards +y), in [0, 1]; a point on the axis has
// none and takes 0.
float around(vec2 xy) {
    return dot(xy, xy) > 0.0 ? fract(atan(xy.y, xy.x) / BASE_TWO_PI) : 0.0;
}

// Where the ray from the eye through `near` (a point on the pixel's ray close to the surface: the
// rasterised proxy's) meets the base surface, with its uv and frame.
BasePoint exact_base(vec3 near) {
    vec3 d = normalize(near - u_eye);
    vec3 q = near - u_base_center;
    float r = u_base_radius;
    BasePoint b;
#if defined(BASE_SPHERE)
    // |q + s d|^2 = r^2; (|q| - r)(|q| + r) keeps c's digits where |q| is close to r
    float len = length(q);
    float s = entry(1.0, dot(q, d), (len - r) * (len + r));
    vec3 n = normalize(q + s * d);
    float st = length(n.xy);  // sin(theta), theta = pi v from the south pole; cos(theta) = -n.z
    b.point = near + s * d;
    b.uv = vec2(around(n.xy), atan(st, -n.z) / BASE_PI);
    b.normal = n;
    b.dpdu = BASE_TWO_PI * r * vec3(-n.y, n.x, 0.0);
    vec2 longitude = st > 0.0 ? n.xy / st : vec2(1.0, 0.0);  // (cos phi, sin phi)
    b.dpdv = BASE_PI * r * vec3(-n.z * longitude, st);
#elif defined(BASE_CYLINDER)
    float len = length(q.xy);
    float s = entry(dot(d.xy, d.xy), dot(q.xy, d.xy), (len - r) * (len + r));
    b.point = near + s * d;
    float z = q.z + s * d.z;
    // the open ends: past them the ray misses the surface (as scenes/surfaces.py's intersect)
    if (z < 0.0 || z > u_base_length) discard;
    vec2 n = normalize(q.xy + s * d.xy);
    b.uv = vec2(around(n), z / u_base_length);
    b.normal = vec3(n, 0.0);
    b.dpdu = BASE_TWO_PI * r * vec3(-n.y, n.x, 0.0);
    b.dpdv = vec3(0.0, 0.0, u_base_length);
#else
#error EXACT_BASE needs BASE_SPHERE or BASE_CYLINDER
#endif
    return b;
}
