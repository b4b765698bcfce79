#version 330 core
// Flat marks on the ground (contact dots under a figure's root, the key-pose ring): a ground-plane
// quad around each disc. Instance rows in an RGBA32F texture, 3 texels each:
// (x, -, z, outer radius), (inner radius, -, -, -), (rgb, alpha).
in vec2 in_corner;   // x: 0 / 1, y: -1 / +1 (the bones' strip, remapped to a square)

uniform sampler2D u_instances;
uniform int u_base;
uniform mat4 u_view_proj;
uniform float u_ground;

flat out vec2 v_center;
flat out float v_outer;
flat out float v_inner;
flat out vec4 v_color;
out vec2 v_xz;

void main() {
    int row = u_base + gl_InstanceID;
    vec4 t0 = texelFetch(u_instances, ivec2(0, row), 0);
    vec4 t1 = texelFetch(u_instances, ivec2(1, row), 0);
    v_color = texelFetch(u_instances, ivec2(2, row), 0);
    v_center = t0.xz; v_outer = t0.w; v_inner = t1.x;
    vec2 xz = t0.xz + (vec2(in_corner.x * 2.0 - 1.0, in_corner.y)) * (t0.w * 1.25 + 0.01);
    v_xz = xz;
    gl_Position = u_view_proj * vec4(xz.x, u_ground, xz.y, 1.0);
}
