#version 330 core
// Instanced capsule: one mesh (unit-sphere offsets split into two hemispheres) serves
// bones (p0 != p1, a capsule) and joints (p0 == p1, a sphere). Instance data lives in
// an RGBA32F texture, 3 texels per instance: (p0, radius), (p1, unused), (rgb, unused),
// so all viewports share one upload and each draws its range via u_base.
in vec3 in_offset;   // unit vector: the surface normal, in the capsule's local frame
in float in_end;     // 0 = hemisphere at p0, 1 = hemisphere at p1

uniform mat4 u_view_proj;
uniform sampler2D u_instances;
uniform int u_base;
uniform bool u_shadow;       // flatten onto the ground along the light direction
uniform vec3 u_light_dir;    // towards the light, normalised, y > 0
uniform float u_ground;

out vec3 v_normal;
out vec3 v_world;
out vec3 v_color;

void main() {
    int row = u_base + gl_InstanceID;
    vec4 a = texelFetch(u_instances, ivec2(0, row), 0);
    vec4 b = texelFetch(u_instances, ivec2(1, row), 0);
    vec4 c = texelFetch(u_instances, ivec2(2, row), 0);
    vec3 axis = b.xyz - a.xyz;
    float len = length(axis);
    vec3 z = len > 1e-6 ? axis / len : vec3(0.0, 1.0, 0.0);
    vec3 helper = abs(z.y) < 0.95 ? vec3(0.0, 1.0, 0.0) : vec3(1.0, 0.0, 0.0);
    vec3 x = normalize(cross(helper, z));
    vec3 y = cross(z, x);
    vec3 n = x * in_offset.x + y * in_offset.y + z * in_offset.z;
    vec3 world = mix(a.xyz, b.xyz, in_end) + n * a.w;
    if (u_shadow) {
        float t = max(world.y - u_ground, 0.0) / u_light_dir.y;
        world = world - u_light_dir * t;
        world.y = u_ground;
    }
    v_normal = n;
    v_world = world;
    v_color = c.rgb;
    gl_Position = u_view_proj * vec4(world, 1.0);
}
