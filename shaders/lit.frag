#version 330 core
// Simple lighting for the figures: key light, hemisphere ambient, a little specular.
in vec3 v_normal;
in vec3 v_world;
in vec3 v_color;

uniform vec3 u_light_dir;   // towards the light
uniform vec3 u_eye;
uniform bool u_shadow;
uniform vec3 u_shadow_color;

out vec4 f_color;

void main() {
    if (u_shadow) {
        // Drawn with MIN blending, so overlapping shadow pieces do not darken twice.
        f_color = vec4(u_shadow_color, 1.0);
        return;
    }
    vec3 n = normalize(v_normal);
    vec3 v = normalize(u_eye - v_world);
    float diffuse = max(dot(n, u_light_dir), 0.0);
    float hemi = 0.5 + 0.5 * n.y;
    vec3 h = normalize(u_light_dir + v);
    float spec = pow(max(dot(n, h), 0.0), 32.0);
    float rim = pow(1.0 - max(dot(n, v), 0.0), 3.0);
    float head = max(dot(n, v), 0.0);   // fill light from the viewer, so faces turned to us read
    vec3 color = v_color * (0.22 + 0.15 * hemi + 0.5 * diffuse + 0.3 * head) + vec3(0.2 * spec) + v_color * 0.12 * rim;
    f_color = vec4(color, 1.0);
}
