// A slice texel's view-independent lighting, for billboard.frag's RELIT path, seen from one side of
// its slice (``side``: 1 the front, the left half of the atlas; -1 the back, the right half).
// shade() turns the normal toward the eye and, seen from behind, mirrors it through the slice; for
// an eye on the slice's normal or opposite it both come down to the sign of dot(n, slice normal),
// and for vertical slices the mirrored normal keeps its height. Stored, each a share that mip
// levels may average (a signed sun term would cancel between neighbouring leaves): sky visibility,
// sky visibility times the ambient's sky/ground mix, the sun on the surface and the sun through it
// (bark lets none through), both times the sun's visibility. Colours, the shadow map, the
// translucency's tint and its forward scattering stay at draw time; the specular highlight, small
// at a slice's distance, is left out.
#include "lighting.glsl"

uniform sampler2D texture1;   // object-space normal, alpha = leaf
uniform sampler2D texture4;   // baked visibility, when has_visibility
uniform bool has_visibility;
uniform vec3 sun_obj;         // toward the sun, in the cloud's own frame
uniform float side;

in vec3 v_normal;
in vec2 v_uv;
out vec4 f_light;

// the stored shares of one texel of the normal (and visibility) atlas
vec4 texel_light(ivec2 p, vec3 qn) {
    vec4 nt = texelFetch(texture1, p, 0);
    vec3 n = normalize(nt.xyz * 2.0 - 1.0);
    if (side < 0.0) n = reflect(n, qn);
    if (dot(n, side * qn) < 0.0) n = -n;
    float sky_vis = 1.0;
    float sun_vis = 1.0;
    if (has_visibility) {
        vec3 vis = texelFetch(texture4, p, 0).rgb;
        sky_vis = vis.r;
        sun_vis = sun_visibility(vis, sun_obj);
    }
    float q = dot(n, sun_obj) * sun_vis;
    return vec4(sky_vis, sky_vis * (0.5 + 0.5 * n.y), max(q, 0.0), nt.a > 0.5 ? max(-q, 0.0) : 0.0);
}

void main() {
    // the atlas has half the normal atlas's texels a side: each of its texels is the mean of the
    // 2 x 2 it covers, lit one by one (lighting filtered, as its mip levels go on to do)
    vec3 qn = normalize(v_normal);
    ivec2 size = textureSize(texture1, 0);
    ivec2 b = clamp(ivec2(floor(v_uv * vec2(size) - 0.5)), ivec2(0), size - 2);
    f_light = 0.25 * (texel_light(b, qn) + texel_light(b + ivec2(1, 0), qn)
                      + texel_light(b + ivec2(0, 1), qn) + texel_light(b + ivec2(1, 1), qn));
}
