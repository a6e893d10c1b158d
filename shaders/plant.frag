#include "lighting.glsl"
#include "shadowmap.glsl"
#include "sun_map.glsl"

uniform sampler2D texture0;
uniform float alpha_cutoff;
uniform vec3 camera_pos;
uniform vec3 view_forward;   // used for orthographic cameras, where all rays are parallel
uniform bool ortho;
uniform float specular;
uniform float shininess;
uniform float translucency;
uniform bool two_sided;
uniform vec4 debug_color;
uniform vec3 debug_band_color;   // LOD view: plants inside the transition band
// The lit reference (bench/bench_lighting.py): the sun's visibility from a shadow
// map of this plant instead of the baked per-vertex estimate.
uniform bool has_sun_map;
#ifdef INSTANCED
flat in float v_keep;
#endif

in vec3 v_world;
in vec3 v_normal;
in vec2 v_uv;
in vec2 v_vis;
out vec4 f_color;

void main() {
    vec4 tex = texture(texture0, v_uv);   // an sRGB texture: the sampler returns linear colour
    if (tex.a < alpha_cutoff) discard;
    vec3 view_dir = ortho ? -view_forward : normalize(camera_pos - v_world);
    vec3 n = normalize(v_normal);
    vec3 c = shade(tex.rgb, n, view_dir, specular, shininess, translucency, two_sided, plant_shadow(v_world, n),
                   v_vis.x, has_sun_map ? sun_map_at(v_world) : v_vis.y);
    f_color = vec4(apply_fog(linear_to_srgb(c), v_world), 1.0);
    vec3 dc = debug_color.rgb;
#ifdef INSTANCED
    if (v_keep < 0.999) dc = debug_band_color;
#endif
    f_color.rgb = mix(f_color.rgb, dc, debug_color.a);
}
