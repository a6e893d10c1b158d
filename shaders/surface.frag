// Canopy surface lit like the plants it replaces: the top-down bake's colour, normal
// and visibility (world frame), stored premultiplied by coverage.
#include "lighting.glsl"
#include "shadowmap.glsl"

// LIGHTING (a #define): 0 the baked normal, 2 colour only (the up normal)
#ifndef LIGHTING
#define LIGHTING 0
#endif

uniform sampler2D texture0;   // albedo (sRGB bytes) x coverage, coverage
uniform sampler2D texture1;   // world normal * 0.5 + 0.5 x coverage, leaf flag
uniform sampler2D texture2;   // visibility (sky, sun gradient) x coverage
uniform sampler2D texture3;   // relief: sky and sun past the neighbouring crowns, height-field normal x, z
uniform float share;          // the surface's part of its crossfade with the plants, (0, 1]
uniform vec4 surface_ramp;    // where the share starts to rise, over what width (m); dip lo, hi (degrees)
uniform vec3 camera_pos;
uniform vec3 leaf_material;
uniform vec4 debug_color;

in vec3 v_world;
in vec2 v_uv;
out vec4 f_color;

// a per-pixel threshold in [0, 1): the screen-door share of a crossfade
float dither(vec2 p) {
    return fract(52.9829189 * fract(dot(floor(p), vec2(0.06711056, 0.00583715))));
}

void main() {
    // Seen across the canopy the texture shrinks along one axis only: its mip level follows the
    // other axis (an isotropic filter would blur the leaves into a smooth sheet; anisotropic
    // filtering is 200x slower on llvmpipe); what that aliases is leaf-scale noise, as the plants'.
    vec2 px = v_uv * vec2(textureSize(texture0, 0));
    float lod = max(0.0, log2(min(length(dFdx(px)), length(dFdy(px)))));
    // The crossfade, then coverage: everything below is wasted on a dropped fragment. The share
    // follows the distance and dip, as the plants' clouds fade out by those of their crowns' tops
    // (client/scene.py, LodConfig.surface_fade_t); the surface is whole by the middle of the
    // ramps, so that it is there wherever the thinning clouds leave a hole.
    vec3 ray = v_world - camera_pos;
    float d = length(ray);
    float dip = degrees(asin(clamp(-ray.y / max(d, 1e-6), -1.0, 1.0)));
    float t = min(clamp((d - surface_ramp.x) / surface_ramp.y, 0.0, 1.0),
                  clamp((dip - surface_ramp.z) / (surface_ramp.w - surface_ramp.z), 0.0, 1.0)) * share;
    if (dither(gl_FragCoord.xy) >= 2.0 * t) discard;
    vec4 albedo = textureLod(texture0, v_uv, lod);
    if (albedo.a < 0.5) discard;
    float inv = 1.0 / albedo.a;
    vec3 view_dir = normalize(camera_pos - v_world);
    vec3 vis = textureLod(texture2, v_uv, lod).rgb * inv;
    vec4 relief = texture(texture3, v_uv);
#if LIGHTING == 0
    // the leaves' own normal: the crowns' slopes away from the sun are in the relief's shadow
    vec3 n = normalize(textureLod(texture1, v_uv, lod).rgb * inv * 2.0 - 1.0);
#else
    vec2 g = relief.ba * 2.0 - 1.0;   // the height field's own normal
    vec3 n = vec3(g.x, sqrt(max(1.0 - dot(g, g), 0.0)), g.y);
#endif
    // The sun gradient was turned into the world's frame by the bake; the relief adds the other
    // crowns. No highlight: the bake's normals are smoother than leaves' (mipmapped, a texel holds several),
    // so the leaves' scattered glints would add up to one sheen across the crowns, as on foil.
    vec3 c = shade(srgb_to_linear(albedo.rgb * inv), n, view_dir, 0.0, leaf_material.y,
                   leaf_material.z, true, plant_shadow(v_world, n), vis.r * relief.r,
                   sun_visibility(vis, sun_dir) * relief.g);
    f_color = vec4(apply_fog(linear_to_srgb(c), v_world), 1.0);
    f_color.rgb = mix(f_color.rgb, debug_color.rgb, debug_color.a);
}
