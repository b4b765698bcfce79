#version 330 core
// A disc (inner <= 0) or ring on the ground, antialiased from screen derivatives; alpha blended.
flat in vec2 v_center;
flat in float v_outer;
flat in float v_inner;
flat in vec4 v_color;
in vec2 v_xz;

out vec4 f_color;

void main() {
    float dist = length(v_xz - v_center);
    float w = 1.5 * max(fwidth(dist), 1e-6);
    float cov = clamp((v_outer - dist) / w + 0.5, 0.0, 1.0);
    if (v_inner > 0.0) cov *= clamp((dist - v_inner) / w + 0.5, 0.0, 1.0);
    if (cov <= 0.0) discard;
    f_color = vec4(v_color.rgb, v_color.a * cov);
}
