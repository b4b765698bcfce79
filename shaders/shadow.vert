#version 330 core
// A bone's shadow on the ground: its endpoints pushed down the light direction onto
// y = u_ground, drawn as a ground-plane quad around that 2D segment (radius r).
in vec2 in_corner;   // x: 0 = p0 end, 1 = p1 end; y: -1 / +1 side

uniform sampler2D u_instances;
uniform int u_base;
uniform mat4 u_view_proj;
uniform vec3 u_light_dir;     // towards the light, world space, y > 0
uniform float u_ground;

flat out vec2 v_a;
flat out vec2 v_b;
flat out float v_r;
out vec2 v_xz;

vec2 on_ground(vec3 p) {
    return (p - u_light_dir * (max(p.y - u_ground, 0.0) / u_light_dir.y)).xz;
}

void main() {
    int row = u_base + gl_InstanceID;
    vec4 t0 = texelFetch(u_instances, ivec2(0, row), 0);
    vec4 t1 = texelFetch(u_instances, ivec2(1, row), 0);
    vec2 a = on_ground(t0.xyz), b = on_ground(t1.xyz);
    float r = t0.w * 1.15;
    v_a = a; v_b = b; v_r = r;
    vec2 d = b - a;
    d = dot(d, d) > 1e-12 ? normalize(d) : vec2(1.0, 0.0);
    vec2 n = vec2(-d.y, d.x);
    float pad = r * 1.5;
    vec2 xz = (in_corner.x < 0.5 ? a - d * pad : b + d * pad) + n * pad * in_corner.y;
    v_xz = xz;
    gl_Position = u_view_proj * vec4(xz.x, u_ground, xz.y, 1.0);
}
