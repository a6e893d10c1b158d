// Bakes one billboard: albedo + coverage, normal (flipped toward the plane's
// front), the pre-lit colour with shadows, and the world point (for the
// visibility pass), into four attachments.
// The camera looks along -plane_normal; a surface facing away from it is pushed
// back in depth, so of two coincident leaf sides the facing one is baked (the
// upper side from above, the lower from below) while a lone leaf still shows.
#include "lighting.glsl"
#include "sun_map.glsl"

uniform sampler2D texture0;
uniform vec3 plane_normal;     // the billboard's front
uniform bool is_leaf;
uniform float specular;
uniform float shininess;
uniform float translucency;

in vec3 v_world;
in vec3 v_normal;
in vec2 v_uv;

layout(location = 0) out vec4 f_albedo;
layout(location = 1) out vec4 f_normal;
layout(location = 2) out vec4 f_prelit;
layout(location = 3) out vec4 f_position;

void main() {
    vec4 tex = texture(texture0, v_uv);
    if (is_leaf && tex.a < 0.5) discard;
    vec3 n = normalize(v_normal);
    bool facing = dot(n, plane_normal) >= 0.0;
    gl_FragDepth = facing ? gl_FragCoord.z : min(gl_FragCoord.z + 1e-3, 1.0);
    if (!facing) n = -n;
    f_albedo = vec4(tex.rgb, 1.0);
    f_normal = vec4(n * 0.5 + 0.5, is_leaf ? 1.0 : 0.0);
    vec3 lit = shade(srgb_to_linear(tex.rgb), n, plane_normal, specular, shininess,
                     translucency, is_leaf, sun_map_at(v_world), 1.0, 1.0);
    f_prelit = vec4(linear_to_srgb(lit), 1.0);
    f_position = vec4(v_world, 1.0);
}
