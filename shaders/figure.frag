#version 330 core
// Ray-cast capsule (iq's capsule intersection; a sphere when both ends coincide) with analytic edge coverage fed to
// alpha-to-coverage, so silhouettes stay antialiased under MSAA; lit in view space.
flat in vec3 v_a;
flat in vec3 v_b;
flat in float v_r;
flat in vec3 v_color;
flat in float v_covered;      // 1: the bone's ends lie inside joint spheres (no caps to test)
noperspective in vec3 v_dir;

uniform mat4 u_proj;
uniform vec3 u_light_view;    // towards the light, view space
uniform float u_pixel;        // angle of one pixel (radians), for edge coverage
uniform bool u_msaa;

out vec4 f_color;

float sphere_hit(vec3 rd, vec3 c, float ra) {
    float b = dot(rd, c);
    float h = b * b - dot(c, c) + ra * ra;
    return h >= 0.0 ? b - sqrt(h) : -1.0;
}

// Ray from the eye (origin) along rd against the capsule pa-pb of radius ra; -1 if missed.
// ``caps``: test the end spheres too (not needed where joint spheres cover the bone's ends).
// Written without loops or arrays: llvmpipe spills those to memory.
float capsule_hit(vec3 rd, vec3 pa, vec3 pb, float ra, bool caps) {
    vec3 ba = pb - pa;
    float baba = dot(ba, ba);
    if (baba <= 1e-10) return sphere_hit(rd, pa, ra);
    float bard = dot(ba, rd);
    float baoa = -dot(ba, pa);
    float rdoa = -dot(rd, pa);
    float a = baba - bard * bard;
    float b = baba * rdoa - baoa * bard;
    float c = baba * dot(pa, pa) - baoa * baoa - ra * ra * baba;
    float h = b * b - a * c;
    if (h >= 0.0 && a > 1e-10) {
        float t = (-b - sqrt(h)) / a;
        float y = baoa + t * bard;
        if (y > 0.0 && y < baba) return t;
    }
    if (!caps) return -1.0;
    float t0 = sphere_hit(rd, pa, ra), t1 = sphere_hit(rd, pb, ra);
    if (t0 > 0.0 && t1 > 0.0) return min(t0, t1);
    return max(t0, t1);
}

void main() {
    vec3 rd = normalize(v_dir);
    vec3 ba = v_b - v_a;
    float baba = max(dot(ba, ba), 1e-12);
    // Closest approach of the ray to the segment: gives edge coverage and a fringe point.
    float bard = dot(ba, rd);
    float denom = baba - bard * bard;
    float s = denom > 1e-10 ? clamp((bard * dot(rd, v_a) - dot(ba, v_a)) / denom, 0.0, 1.0) : 0.0;
    vec3 c = v_a + ba * s;
    vec3 on_ray = rd * max(dot(c, rd), 0.0);
    float dist = length(on_ray - c);
    float px = max(dot(c, rd), 1e-4) * u_pixel;
    float coverage = clamp((v_r - dist) / px + 0.5, 0.0, 1.0);
    if (coverage <= 0.0 || (!u_msaa && coverage < 0.5)) discard;

    float t = capsule_hit(rd, v_a, v_b, v_r, v_covered < 0.5);
    vec3 hit, n;
    if (t > 0.0) {
        hit = rd * t;
        float h = clamp(dot(hit - v_a, ba) / baba, 0.0, 1.0);
        n = normalize(hit - (v_a + ba * h));
    } else {                               // the antialiased fringe just outside the silhouette
        n = normalize(on_ray - c + vec3(0.0, 0.0, 1e-6));
        hit = c + n * v_r;
    }
    vec4 clip = u_proj * vec4(hit, 1.0);
    gl_FragDepth = clamp(0.5 * clip.z / clip.w + 0.5, 0.0, 1.0);

    vec3 v = -rd;
    float diffuse = max(dot(n, u_light_view), 0.0);
    float hemi = 0.5 + 0.5 * n.y;
    vec3 hv = normalize(u_light_view + v);
    float spec = max(dot(n, hv), 0.0);
    spec *= spec; spec *= spec; spec *= spec; spec *= spec; spec *= spec;   // ^32
    float head = max(dot(n, v), 0.0);   // fill light from the viewer, so faces turned to us read
    float rim = (1.0 - head) * (1.0 - head) * (1.0 - head);
    vec3 color = v_color * (0.22 + 0.15 * hemi + 0.5 * diffuse + 0.3 * head) + vec3(0.2 * spec) + v_color * 0.12 * rim;
    f_color = vec4(color, coverage);
}
