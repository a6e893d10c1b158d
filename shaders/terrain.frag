// Forest floor: moss and litter by slope and a cheap procedural variation.
#include "lighting.glsl"
uniform vec4 debug_color;
in vec3 v_world;
in vec3 v_normal;
out vec4 f_color;

float hash(vec2 p) { return fract(sin(dot(p, vec2(127.1, 311.7))) * 43758.5453); }
float noise(vec2 p) {
    vec2 i = floor(p), f = fract(p);
    vec2 u = f * f * (3.0 - 2.0 * f);
    return mix(mix(hash(i), hash(i + vec2(1, 0)), u.x), mix(hash(i + vec2(0, 1)), hash(i + vec2(1, 1)), u.x), u.y);
}

void main() {
    vec3 n = normalize(v_normal);
    float v = 0.6 * noise(v_world.xz * 0.15) + 0.4 * noise(v_world.xz * 1.3);
    vec3 moss = mix(vec3(0.20, 0.27, 0.10), vec3(0.30, 0.33, 0.14), v);
    vec3 litter = vec3(0.33, 0.26, 0.17);
    float steep = smoothstep(0.85, 0.65, n.y);
    vec3 albedo = mix(moss, litter, max(steep, 0.35 * v));
    vec3 view_dir = normalize(fog_origin - v_world);
    vec3 c = shade(srgb_to_linear(albedo), n, view_dir, 0.0, 1.0, 0.0, false, 1.0);
    f_color = vec4(apply_fog(linear_to_srgb(c), v_world), 1.0);
    f_color.rgb = mix(f_color.rgb, debug_color.rgb, debug_color.a);
}
