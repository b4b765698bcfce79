#version 330 core
// Shadow shape: distance to the 2D segment, edge coverage from screen derivatives.
// Drawn with MIN blending, so overlapping pieces do not darken twice.
flat in vec2 v_a;
flat in vec2 v_b;
flat in float v_r;
in vec2 v_xz;

uniform vec3 u_shadow_color;
uniform bool u_msaa;

out vec4 f_color;

void main() {
    vec2 ba = v_b - v_a;
    float h = clamp(dot(v_xz - v_a, ba) / max(dot(ba, ba), 1e-12), 0.0, 1.0);
    float dist = length(v_xz - v_a - ba * h);
    float w = max(fwidth(dist), 1e-6);
    float coverage = clamp((v_r - dist) / w + 0.5, 0.0, 1.0);
    if (coverage <= 0.0 || (!u_msaa && coverage < 0.5)) discard;
    f_color = vec4(u_shadow_color, coverage);
}
