#version 330 core
// Procedural grid lines, antialiased with screen-space derivatives, fading to the background.
// Kept cheap: llvmpipe shades every sample under MSAA and the ground covers much of a view.
in vec2 v_xz;

uniform vec2 u_center;
uniform float u_extent;
uniform float u_cell;          // minor line spacing (skeleton heights); major lines every 4
uniform vec3 u_ground_color;
uniform vec3 u_line_color;
uniform vec3 u_background;
uniform vec3 u_marker;         // (x, z, radius) of a ring on the ground; radius <= 0: none
uniform vec3 u_marker_color;

out vec4 f_color;

float grid_line(vec2 q, vec2 d, float width) {
    vec2 g = abs(fract(q - 0.5) - 0.5) / max(d, 1e-6);
    float line = 1.0 - min(min(g.x, g.y) / width, 1.0);
    // Cells under a few pixels would alias: fade those lines out.
    return line * (1.0 - smoothstep(0.15, 0.5, max(d.x, d.y)));
}

void main() {
    vec2 rel = v_xz - u_center;
    float dist2 = dot(rel, rel) / (u_extent * u_extent);
    if (dist2 >= 1.0) {
        f_color = vec4(u_background, 1.0);
        return;
    }
    vec2 q = v_xz / u_cell;
    vec2 d = fwidth(q);
    float minor = grid_line(q, d, 1.0);
    float major = grid_line(q * 0.25, d * 0.25, 1.6);
    vec3 color = mix(u_ground_color, u_line_color, max(minor * 0.45, major * 0.85));
    if (u_marker.z > 0.0) {
        // Ring marking the current key pose (under the figure's root).
        float r = abs(length(v_xz - u_marker.xy) - u_marker.z);
        color = mix(color, u_marker_color, 1.0 - smoothstep(0.012, 0.012 + 1.5 * fwidth(r), r));
    }
    color = mix(color, u_background, smoothstep(0.2, 1.0, dist2));
    f_color = vec4(color, 1.0);
}
