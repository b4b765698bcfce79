#version 330 core
// Ground plane: a square of half-size u_extent centred under u_center at height u_ground.
in vec2 in_corner;   // in [-1, 1]^2

uniform mat4 u_view_proj;
uniform vec2 u_center;
uniform float u_extent;
uniform float u_ground;

out vec2 v_xz;

void main() {
    v_xz = u_center + in_corner * u_extent;
    gl_Position = u_view_proj * vec4(v_xz.x, u_ground, v_xz.y, 1.0);
}
