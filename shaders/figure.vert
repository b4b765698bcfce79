#version 330 core
// Bones and joints as ray-cast capsule impostors: one screen-space quad per instance.
// (A capsule with p0 == p1 is a sphere, so joints use the same path.) Instance data lives in
// an RGBA32F texture, 3 texels per row: (p0, radius), (p1, ends covered), (rgb, -); all viewports share
// one upload and each draws its range from row u_base. llvmpipe shades vertices on the
// calling thread and rasterises MSAA per sample, so 2 triangles per bone beats a mesh.
in vec2 in_corner;   // x: 0 = p0 end, 1 = p1 end; y: -1 / +1 side

uniform sampler2D u_instances;
uniform int u_base;
uniform mat4 u_view;
uniform mat4 u_proj;
uniform float u_aspect;
uniform float u_near;
uniform float u_pixel_q;   // one pixel in q units (2 / viewport height)

flat out vec3 v_a;        // view-space endpoints, radius, colour
flat out vec3 v_b;
flat out float v_r;
flat out vec3 v_color;
flat out float v_covered;
noperspective out vec3 v_dir;   // view-space ray direction through this pixel

// Largest distance in q units from a sphere's projected centre to its silhouette.
float silhouette(vec3 p, float r, float f) {
    float len = length(p);
    float alpha = asin(min(r / len, 0.99));
    float theta = acos(clamp(-p.z / len, -1.0, 1.0));
    float hi = min(theta + alpha, 1.5);               // < 90 degrees: near-plane clipping keeps it so
    return f * (tan(hi) - tan(theta)) * 1.02;
}

void main() {
    int row = u_base + gl_InstanceID;
    vec4 t0 = texelFetch(u_instances, ivec2(0, row), 0);
    vec4 t1 = texelFetch(u_instances, ivec2(1, row), 0);
    vec4 t2 = texelFetch(u_instances, ivec2(2, row), 0);
    float r = t0.w;
    vec3 a = (u_view * vec4(t0.xyz, 1.0)).xyz;
    vec3 b = (u_view * vec4(t1.xyz, 1.0)).xyz;
    v_a = a; v_b = b; v_r = r; v_color = t2.rgb; v_covered = t1.w;

    // Keep the quad in front of the near plane: clip the segment there, cull if all behind.
    float zlim = -(u_near + r);
    if (a.z > zlim && b.z > zlim) { gl_Position = vec4(2.0, 2.0, 2.0, 1.0); v_dir = vec3(0.0); return; }
    if (a.z > zlim) a = mix(b, a, (zlim - b.z) / (a.z - b.z));
    if (b.z > zlim) b = mix(a, b, (zlim - a.z) / (b.z - a.z));

    // Isotropic screen space q = (ndc.x * aspect, ndc.y); focal length f = proj[1][1].
    float f = u_proj[1][1];
    vec2 qa = f * a.xy / -a.z;
    vec2 qb = f * b.xy / -b.z;
    // Projected radius: the far-side extent of a sphere's silhouette off the view axis (exact,
    // so quads near the centre of the view stay tight), plus a pixel for edge coverage.
    float rho = max(silhouette(a, r, f), silhouette(b, r, f)) + 1.0 * u_pixel_q;
    vec2 d = qb - qa;
    d = dot(d, d) > 1e-12 ? normalize(d) : vec2(1.0, 0.0);
    vec2 n = vec2(-d.y, d.x);
    // A bone whose ends lie inside (wider) joint spheres (t1.w = 1) needs no end caps: its quad
    // stops a pixel past the ends, which saves a third of a bone's shaded pixels.
    float ext = t1.w > 0.5 ? 1.5 * u_pixel_q : rho;
    vec2 q = (in_corner.x < 0.5 ? qa - d * ext : qb + d * ext) + n * rho * in_corner.y;
    vec2 ndc = vec2(q.x / u_aspect, q.y);
    v_dir = vec3(ndc.x / u_proj[0][0], ndc.y / u_proj[1][1], -1.0);
    gl_Position = vec4(ndc, 0.0, 1.0);
}
