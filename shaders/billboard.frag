// Billboards lit like the geometry they replace (paper, sec. 3): the normal
// comes from the baked normal texture and is flipped toward the viewer.
#include "lighting.glsl"
#include "shadowmap.glsl"

// LIGHTING (a #define, one program per mode): 0 normal texture, 1 pre-lit, 2 colour only (quad normal)
#ifndef LIGHTING
#define LIGHTING 0
#endif

uniform sampler2D texture0;   // albedo (sRGB texture) + dithered coverage; with has_back the front's | the back's
uniform sampler2D texture1;   // object-space normal, alpha = leaf
uniform sampler2D texture2;   // pre-lit colour
uniform sampler2D texture4;   // baked visibility (shared/render/visibility.py), when has_visibility
#ifdef RELIT
uniform sampler2D texture5;   // the slices' lighting atlas (relight.frag)
#endif
uniform bool has_back;        // leaves whose two sides differ: texture0 is twice as wide
uniform bool has_visibility;
uniform float alpha_cutoff;   // 0.5 shows all coverage; 1.0 shows nothing (crossfade)
uniform vec3 camera_pos;
uniform vec3 view_forward;
uniform bool ortho;
uniform vec3 leaf_material;   // specular, shininess, translucency
uniform vec3 bark_material;
uniform mat3 m_model_normal;  // rotation part of m_model (uniform scale)
#ifdef SLICE_SETS
in vec3 v_fog;                // fog per vertex (billboard.vert)
in vec3 v_air;
uniform vec3 slice_ramp;      // start, width (m), 1 when on: a fragment shows by its share of the cut
uniform vec3 slice_old;       // (shared/render/slice_cut.py; its tile's plants by the rest): the ramp
uniform vec4 slice_new;       // about the old centre and the new one (xyz), mixed by w
#endif

uniform vec4 debug_color;      // rgb, and how much of it replaces the shading (LOD view)
uniform vec3 debug_band_color; // LOD view: billboards still fading in

in vec3 v_world;
in vec3 v_normal;
in vec2 v_uv;
flat in vec2 v_yaw;
#ifdef INSTANCED
flat in float v_threshold;
#endif
out vec4 f_color;

vec3 fogged(vec3 srgb) {
#ifdef SLICE_SETS
    return mix(srgb, v_air, v_fog);
#else
    return apply_fog(srgb, v_world);
#endif
}

void main() {
#ifdef SLICE_SETS
    // Horizon slices, two sets each a whole picture of the tile: a set keeps the share w of its
    // texels by how squarely it faces the eye (SLICE_SET_POWER in billboards.py), times the share
    // the slice cut gives where the tile's plants are drawn too. Which texels, a hash of the
    // texel of the mip level in use decides: the coverage's own dither would not do, the
    // coverage-keeping mips average it away. Before any fetch: most of a near slice's fragments
    // end here.
    vec2 eye_h = (ortho ? -view_forward : camera_pos - v_world).xz;
    vec2 qn = v_normal.xz;
    float ca = pow(abs(dot(eye_h, qn)), float(SLICE_SETS));
    float cb = pow(abs(dot(eye_h, vec2(-qn.y, qn.x))), float(SLICE_SETS));
    float w = (ca + 1e-12) / (ca + cb + 2e-12);
    vec2 size0 = vec2(textureSize(texture0, 0));
    if (has_back) size0.x *= 0.5;   // the front's half
    vec2 texel = v_uv * size0;
    float mip = floor(max(0.0, log2(max(length(dFdx(texel)), length(dFdy(texel))))));
    uvec2 cell = uvec2(floor(texel / exp2(mip)));
    uint h = cell.x * 1664525u + cell.y * 1013904223u + uint(mip) * 374761393u;
    h = (h ^ (h >> 16)) * 0x7feb352du;
    h = (h ^ (h >> 15)) * 0x846ca68bu;
    h ^= h >> 16;
    if (slice_ramp.z > 0.5) {
        float width = max(slice_ramp.y, 1e-6);   // 0: a step
        float a = clamp((length(slice_old - v_world) - slice_ramp.x) / width, 0.0, 1.0);
        float b = clamp((length(slice_new.xyz - v_world) - slice_ramp.x) / width, 0.0, 1.0);
        w *= mix(a, b, slice_new.w);
    }
    if (float(h) * (1.0 / 4294967296.0) >= w) discard;
#endif
    // Coverage first: everything below is wasted on a fragment the alpha test drops. With
    // has_back it comes from the half of the atlas for the side the eye sees, with that side's
    // colour (from behind, the side that faces the viewer; the coverage is the front's in both).
    bool facing = dot(v_normal, ortho ? -view_forward : camera_pos - v_world) >= 0.0;
    vec2 uv0 = has_back ? vec2(0.5 * v_uv.x + (facing ? 0.0 : 0.5), v_uv.y) : v_uv;
    vec4 albedo = texture(texture0, uv0);   // an sRGB texture: the sampler returns linear colour
#ifdef INSTANCED
    float cutoff = max(alpha_cutoff, v_threshold);
#else
    float cutoff = alpha_cutoff;
#endif
    if (albedo.a < cutoff) discard;
#if LIGHTING == 1
    f_color = vec4(fogged(texture(texture2, v_uv).rgb), 1.0);
    f_color.rgb = mix(f_color.rgb, debug_color.rgb, debug_color.a);
#elif defined(RELIT)
    // The texel's lighting from the atlas relight.frag wrote for this sun, the front's in its left
    // half and the back's in its right; per fragment only what depends on the eye (the side it
    // sees, the glow through leaves toward the sun) and the shadow map
    vec3 to_eye = ortho ? -view_forward : camera_pos - v_world;
    vec4 lit = texture(texture5, vec2(0.5 * v_uv.x + (facing ? 0.0 : 0.5), v_uv.y));
    float sun = plant_shadow(v_world, normalize(v_normal));
    float forward = max(dot(-normalize(to_eye), sun_dir), 0.0);
    forward *= forward;
    forward *= forward;
    vec3 e = lit.r * ground_color + lit.g * (sky_color - ground_color)
           + sun_color * sun * (lit.b + vec3(1.0, 1.0, 0.55) * leaf_material.z * lit.a * (0.7 + 0.8 * forward));
    f_color = vec4(fogged(linear_to_srgb(albedo.rgb * e)), 1.0);
    f_color.rgb = mix(f_color.rgb, debug_color.rgb, debug_color.a);
#else
    vec4 nt = texture(texture1, v_uv);
    bool leaf = nt.a > 0.5;
    vec3 view_dir = ortho ? -view_forward : normalize(camera_pos - v_world);
    vec3 quad_n = normalize(v_normal);
    vec3 n = quad_n;
#if LIGHTING == 0
#ifdef INSTANCED
    vec3 o = nt.xyz * 2.0 - 1.0;
    n = normalize(vec3(v_yaw.x * o.x + v_yaw.y * o.z, o.y, -v_yaw.y * o.x + v_yaw.x * o.z));
#else
    n = normalize(m_model_normal * (nt.xyz * 2.0 - 1.0));
#endif
    // The texture holds the surface seen from the quad's front. From behind,
    // the cluster's far side shows: mirror the normal through the quad's
    // plane (a plain flip would also mirror left and right).
    if (dot(quad_n, view_dir) < 0.0) n = reflect(n, quad_n);
#endif
    vec3 m = leaf ? leaf_material : bark_material;
    float sky_vis = 1.0;
    float sun_vis = 1.0;
    if (has_visibility) {
        vec3 vis = texture(texture4, v_uv).rgb;
        // the sun in the cloud's own frame: the inverse of its yaw (or model rotation)
#ifdef INSTANCED
        vec3 sun_obj = vec3(v_yaw.x * sun_dir.x - v_yaw.y * sun_dir.z, sun_dir.y, v_yaw.y * sun_dir.x + v_yaw.x * sun_dir.z);
#else
        vec3 sun_obj = transpose(m_model_normal) * sun_dir;
#endif
        sky_vis = vis.r;
        sun_vis = sun_visibility(vis, sun_obj);
    }
    vec3 c = shade(albedo.rgb, n, view_dir, m.x, m.y, leaf ? m.z : 0.0, true, plant_shadow(v_world, quad_n), sky_vis, sun_vis);
    f_color = vec4(fogged(linear_to_srgb(c)), 1.0);
    vec3 dc = debug_color.rgb;
#ifdef INSTANCED
    if (v_threshold > 0.501) dc = debug_band_color;
#endif
    f_color.rgb = mix(f_color.rgb, dc, debug_color.a);
#endif
}
