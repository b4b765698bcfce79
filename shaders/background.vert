#version 330 core
// Full-viewport quad in NDC: paints one viewport's background and far depth (instead of a
// scissored clear, which is slow on llvmpipe with MSAA).
in vec2 in_corner;

void main() {
    gl_Position = vec4(in_corner, 1.0, 1.0);
}
