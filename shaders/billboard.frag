// Billboards lit like the geometry they replace (paper, sec. 3): the normal
// comes from the baked normal texture and is flipped toward the viewer.
#include "lighting.glsl"

uniform sampler2D texture0;   // albedo + dithered coverage
uniform sampler2D texture1;   // object-space normal, alpha = leaf
uniform sampler2D texture2;   // pre-lit colour
uniform int lighting_mode;    // 0 normal texture, 1 pre-lit, 2 colour only (quad normal)
uniform float alpha_cutoff;   // 0.5 shows all coverage; 1.0 shows nothing (crossfade)
uniform vec3 camera_pos;
uniform vec3 view_forward;
uniform bool ortho;
uniform vec3 leaf_material;   // specular, shininess, translucency
uniform vec3 bark_material;
uniform mat3 m_model_normal;  // rotation part of m_model (uniform scale)

in vec3 v_world;
in vec3 v_normal;
in vec2 v_uv;
out vec4 f_color;

void main() {
    vec4 albedo = texture(texture0, v_uv);
    if (albedo.a < alpha_cutoff) discard;
    if (lighting_mode == 1) {
        f_color = vec4(texture(texture2, v_uv).rgb, 1.0);
        return;
    }
    vec4 nt = texture(texture1, v_uv);
    bool leaf = nt.a > 0.5;
    vec3 view_dir = ortho ? -view_forward : normalize(camera_pos - v_world);
    vec3 quad_n = normalize(v_normal);
    vec3 n = quad_n;
    if (lighting_mode == 0) {
        n = normalize(m_model_normal * (nt.xyz * 2.0 - 1.0));
        // The texture holds the surface seen from the quad's front. From behind,
        // the cluster's far side shows: mirror the normal through the quad's
        // plane (a plain flip would also mirror left and right).
        if (dot(quad_n, view_dir) < 0.0) n = reflect(n, quad_n);
    }
    vec3 m = leaf ? leaf_material : bark_material;
    vec3 c = shade(srgb_to_linear(albedo.rgb), n, view_dir, m.x, m.y, leaf ? m.z : 0.0, true, 1.0);
    f_color = vec4(linear_to_srgb(c), 1.0);
}
