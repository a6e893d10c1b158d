// Far tiles lit like billboard clouds; the species' atlases are layers of one array.
#include "lighting.glsl"

uniform sampler2DArray texture0;   // albedo (sRGB bytes: moderngl makes no sRGB arrays) + coverage
uniform sampler2DArray texture1;   // object-space normal, alpha = leaf
uniform sampler2DArray texture2;   // baked visibility in the species' frame (shared/render/visibility.py)
uniform float alpha_cutoff;
uniform vec3 camera_pos;
uniform vec3 leaf_material;
uniform vec3 bark_material;
uniform int lighting_mode;         // 0 normal texture, 2 colour only (1 pre-lit has no far variant)

uniform vec3 slice_normal;
uniform vec4 debug_color;         // BAKE: the horizon slice's front

in vec3 v_world;
in vec3 v_normal;
in vec2 v_uv;
flat in float v_layer;
flat in vec2 v_yaw;
#ifdef BAKE
layout(location = 0) out vec4 f_albedo;
layout(location = 1) out vec4 f_normal;
layout(location = 2) out vec4 f_visibility;
#else
out vec4 f_color;
#endif

void main() {
    vec3 uvw = vec3(v_uv, v_layer);
    vec4 albedo = texture(texture0, uvw);
    // Box-filtered mips thin alpha-tested foliage with distance; scaling alpha
    // by the mip level keeps the coverage (array mips cannot be uploaded per level).
    vec2 px = v_uv * vec2(textureSize(texture0, 0).xy);
    float lod = max(0.0, log2(max(length(dFdx(px)), length(dFdy(px)))));
    if (albedo.a * (1.0 + 0.35 * lod) < alpha_cutoff) discard;
    vec3 view_dir = normalize(camera_pos - v_world);
    vec3 quad_n = normalize(v_normal);
    vec3 n = quad_n;
    vec4 nt = texture(texture1, uvw);
    bool leaf = nt.a > 0.5;
    vec3 vis = texture(texture2, uvw).rgb;
    if (lighting_mode == 0) {
        vec3 o = nt.xyz * 2.0 - 1.0;
        // yaw about +Y: x' = c x + s z, z' = -s x + c z
        n = normalize(vec3(v_yaw.x * o.x + v_yaw.y * o.z, o.y, -v_yaw.y * o.x + v_yaw.x * o.z));
        if (dot(quad_n, view_dir) < 0.0) n = reflect(n, quad_n);
    }
#ifdef BAKE
    // Horizon slices store what the billboard pass reads: albedo + coverage and
    // the world normal turned toward the slice's front.
    vec3 o = nt.xyz * 2.0 - 1.0;
    vec3 wn = normalize(vec3(v_yaw.x * o.x + v_yaw.y * o.z, o.y, -v_yaw.y * o.x + v_yaw.x * o.z));
    if (dot(wn, slice_normal) < 0.0) wn = -wn;
    f_albedo = vec4(albedo.rgb, 1.0);
    f_normal = vec4(wn * 0.5 + 0.5, step(0.5, nt.a));  // the leaf flag stays a flag: one bit a texel on the wire
    // and the visibility with its gradient turned by the plant's yaw into the world's frame
    vec2 g = vis.gb * 2.0 - 1.0;
    vec2 gw = vec2(v_yaw.x * g.x + v_yaw.y * g.y, -v_yaw.y * g.x + v_yaw.x * g.y);
    f_visibility = vec4(vis.r, gw * 0.5 + 0.5, 1.0);
    return;
#endif
    vec3 m = leaf ? leaf_material : bark_material;
    // the sun in the plant's own frame: the inverse of its yaw
    vec3 sun_obj = vec3(v_yaw.x * sun_dir.x - v_yaw.y * sun_dir.z, sun_dir.y, v_yaw.y * sun_dir.x + v_yaw.x * sun_dir.z);
    vec3 c = shade(srgb_to_linear(albedo.rgb), n, view_dir, m.x, m.y, leaf ? m.z : 0.0, true, 1.0,
                   vis.r, sun_visibility(vis, sun_obj));
#ifndef BAKE
    f_color = vec4(apply_fog(linear_to_srgb(c), v_world), 1.0);
    f_color.rgb = mix(f_color.rgb, debug_color.rgb, debug_color.a);
#endif
}
