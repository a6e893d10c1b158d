// Forest floor: moss and litter by slope and a cheap procedural variation;
// lakes where the vertex shader found the ground under water (WATER: tiles that reach below the
// water level; llvmpipe runs both sides of a branch that varies across a block, so a dry tile's
// program leaves the water out: 57 -> 31 ms of a mixed-300 frame's terrain CPU at 1024 x 768).
#include "lighting.glsl"
#include "shadowmap.glsl"
uniform vec4 debug_color;
in vec3 v_world;
in vec3 v_normal;
in float v_depth;            // signed: metres of water above the ground, negative on land
out vec4 f_color;

float hash(vec2 p) { return fract(sin(dot(p, vec2(127.1, 311.7))) * 43758.5453); }
float noise(vec2 p) {
    vec2 i = floor(p), f = fract(p);
    vec2 u = f * f * (3.0 - 2.0 * f);
    return mix(mix(hash(i), hash(i + vec2(1, 0)), u.x), mix(hash(i + vec2(0, 1)), hash(i + vec2(1, 1)), u.x), u.y);
}

#ifdef WATER
vec3 water(vec3 view_dir) {
    // The sky's colour by Fresnel (Schlick), the lake bed's dark green-blue through it,
    // the sun's glint, and a shore that shades into the bed.
    vec3 n = vec3(0.0, 1.0, 0.0);
    float cos_v = max(dot(n, view_dir), 0.0);
    float fresnel = 0.02 + 0.98 * pow(1.0 - cos_v, 5.0);
    vec3 deep = mix(vec3(0.09, 0.13, 0.11), vec3(0.03, 0.07, 0.10), clamp(v_depth / 3.0, 0.0, 1.0));
    vec3 sky = mix(fog_color, sky_color * 1.6, 0.35);
    vec3 h = normalize(sun_dir + view_dir);
    vec3 glint = sun_color * pow(max(dot(n, h), 0.0), 400.0) * 2.0;
    return srgb_to_linear(mix(deep, sky, fresnel)) + glint;
}
#endif

vec3 ground(vec3 view_dir) {
    vec3 n = normalize(v_normal);
    float v = 0.6 * noise(v_world.xz * 0.15) + 0.4 * noise(v_world.xz * 1.3);
    vec3 moss = mix(vec3(0.20, 0.27, 0.10), vec3(0.30, 0.33, 0.14), v);
    vec3 litter = vec3(0.33, 0.26, 0.17);
    float steep = smoothstep(0.85, 0.65, n.y);
    vec3 albedo = mix(moss, litter, max(steep, 0.35 * v));
    return shade(srgb_to_linear(albedo), n, view_dir, 0.0, 1.0, 0.0, false,
                 ground_shadow(v_world, n) * canopy_factor(v_world), 1.0, 1.0);
}

void main() {
    vec3 view_dir = normalize(fog_origin - v_world);
#ifdef WATER
    // the shore over about one pixel: the share of it under water
    float wet = clamp(0.5 + v_depth / max(fwidth(v_depth), 1e-4), 0.0, 1.0);
    vec3 c;
    if (wet >= 1.0) {
        c = water(view_dir);
    } else if (wet <= 0.0) {
        c = ground(view_dir);
    } else {
        c = mix(ground(view_dir), water(view_dir), wet);
    }
#else
    vec3 c = ground(view_dir);
#endif
    f_color = vec4(apply_fog(linear_to_srgb(c), v_world), 1.0);
    f_color.rgb = mix(f_color.rgb, debug_color.rgb, debug_color.a);
}
