#version 330 core
// Procedural grid lines, antialiased with screen-space derivatives, fading to the background.
in vec2 v_xz;

uniform vec2 u_center;
uniform float u_extent;
uniform float u_cell;          // minor line spacing (skeleton heights)
uniform vec3 u_ground_color;
uniform vec3 u_line_color;
uniform vec3 u_background;
uniform vec3 u_marker;         // (x, z, radius) of a ring on the ground; radius <= 0: none
uniform vec3 u_marker_color;

out vec4 f_color;

float grid_line(vec2 p, float spacing, float width) {
    vec2 q = p / spacing;
    vec2 d = fwidth(q);
    vec2 g = abs(fract(q - 0.5) - 0.5) / max(d, 1e-6);
    float line = 1.0 - min(min(g.x, g.y) / width, 1.0);
    // Cells under a few pixels would alias: fade those lines out.
    return line * (1.0 - smoothstep(0.15, 0.5, max(d.x, d.y)));
}

void main() {
    float minor = grid_line(v_xz, u_cell, 1.0);
    float major = grid_line(v_xz, u_cell * 4.0, 1.6);
    vec3 color = mix(u_ground_color, u_line_color, max(minor * 0.45, major * 0.85));
    float dist = length(v_xz - u_center) / u_extent;
    color = mix(color, u_background, smoothstep(0.45, 1.0, dist));
    if (u_marker.z > 0.0) {
        // Ring marking the current key pose (under the figure's root).
        float d = abs(length(v_xz - u_marker.xy) - u_marker.z);
        float w = max(fwidth(d), 1e-6);
        float ring = 1.0 - smoothstep(0.012, 0.012 + 1.5 * w, d);
        color = mix(color, u_marker_color, ring);
    }
    f_color = vec4(color, 1.0);
}
