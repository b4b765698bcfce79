#version 330 core
uniform vec3 u_background;
out vec4 f_color;

void main() {
    f_color = vec4(u_background, 1.0);
}
