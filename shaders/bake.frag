// Bakes one billboard: albedo + coverage, normal (flipped toward the plane's
// front), and the pre-lit colour with shadows, into three attachments.
// The camera looks along -plane_normal; a surface facing away from it is pushed
// back in depth, so of two coincident leaf sides the facing one is baked (the
// upper side from above, the lower from below) while a lone leaf still shows.
#include "lighting.glsl"

uniform sampler2D texture0;
uniform sampler2DShadow shadow_map;
uniform mat4 m_light;          // world -> shadow map clip space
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

float shadow_at(vec3 world) {
    vec4 p = m_light * vec4(world, 1.0);
    vec3 s = p.xyz / p.w * 0.5 + 0.5;
    // 3x3 PCF: soft enough that single leaves do not speckle the texture.
    float sum = 0.0;
    vec2 texel = 1.0 / vec2(textureSize(shadow_map, 0));
    for (int i = -1; i <= 1; i++)
        for (int j = -1; j <= 1; j++)
            sum += texture(shadow_map, vec3(s.xy + vec2(i, j) * texel, s.z - 0.002));
    return sum / 9.0;
}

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
                     translucency, is_leaf, shadow_at(v_world));
    f_prelit = vec4(linear_to_srgb(lit), 1.0);
}
