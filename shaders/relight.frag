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

void main() {
    vec4 nt = textureLod(texture1, v_uv, 0.0);
    vec3 n = normalize(nt.xyz * 2.0 - 1.0);
    vec3 qn = normalize(v_normal);
    if (side < 0.0) n = reflect(n, qn);
    if (dot(n, side * qn) < 0.0) n = -n;
    float sky_vis = 1.0;
    float sun_vis = 1.0;
    if (has_visibility) {
        vec3 vis = textureLod(texture4, v_uv, 0.0).rgb;
        sky_vis = vis.r;
        sun_vis = sun_visibility(vis, sun_obj);
    }
    float q = dot(n, sun_obj) * sun_vis;
    f_light = vec4(sky_vis, sky_vis * (0.5 + 0.5 * n.y), max(q, 0.0), nt.a > 0.5 ? max(-q, 0.0) : 0.0);
}
