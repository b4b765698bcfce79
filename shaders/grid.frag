#version 330 core
// Procedural grid lines, antialiased with screen-space derivatives, fading to the background.
// Kept lean: the ground covers much of a view and llvmpipe shades it on the CPU.
in vec2 v_xz;

uniform vec2 u_center;
uniform float u_extent;
uniform float u_cell;          // minor line spacing (skeleton heights); major lines every 4
uniform vec3 u_ground_color;
uniform vec3 u_line_color;
uniform vec3 u_background;

out vec4 f_color;

void main() {
    vec2 q = v_xz * (1.0 / u_cell);
    vec2 d = max(fwidth(q), vec2(1e-6));
    vec2 qm = q * 0.25;
    // Distance to the nearest line in pixels, per axis, for minor and major lines.
    vec2 gm = abs(fract(q - 0.5) - 0.5) / d;
    vec2 gM = abs(fract(qm - 0.5) - 0.5) / (d * 0.25);
    float minor = 1.0 - min(min(gm.x, gm.y), 1.0);
    float major = 1.0 - min(min(gM.x, gM.y) * 0.625, 1.0);
    // Cells under a few pixels would alias: fade the minor lines out there.
    minor *= clamp(2.5 - 5.0 * max(d.x, d.y), 0.0, 1.0);
    vec3 color = mix(u_ground_color, u_line_color, max(minor * 0.45, major * 0.85));
    vec2 rel = (v_xz - u_center) / u_extent;
    color = mix(color, u_background, clamp(dot(rel, rel) * 1.25 - 0.25, 0.0, 1.0));
    f_color = vec4(color, 1.0);
}
