// Shared lighting model: the geometry and the billboards both call shade(),
// so a billboard lit from its normal texture matches the plant it replaces.
uniform vec3 sun_dir;       // unit, world space, pointing toward the sun
uniform vec3 sun_color;
uniform vec3 sky_color;     // hemisphere ambient from above
uniform vec3 ground_color;  // and from below

vec3 srgb_to_linear(vec3 c) { return pow(c, vec3(2.2)); }
vec3 linear_to_srgb(vec3 c) { return pow(clamp(c, 0.0, 1.0), vec3(1.0 / 2.2)); }

// Baked visibility (shared/render/visibility.py), as its atlas or vertex stores it:
// r how much of the sky a point sees past its own plant, gb = 0.5 + 0.5 * the
// horizontal gradient of the sun's visibility. sun_obj: toward the sun, in the
// plant's own frame (the gradient turns with the plant).
float sun_visibility(vec3 vis, vec3 sun_obj) {
    return clamp(vis.r + dot(vis.gb * 2.0 - 1.0, sun_obj.xz), 0.0, 1.0);
}

// n: surface normal; view_dir: unit vector from the surface to the eye.
// two_sided leaves flip n toward the viewer (paper, sec. 3) so both faces light.
// translucency lets light from behind a leaf through, tinted yellow-green.
// shadow: the run-time sun factor (shadow maps); sky_vis and sun_vis: the baked
// visibility of the sky (scales the ambient) and of the sun (scales with shadow
// everything the sun lights, the light through a leaf included).
vec3 shade(vec3 albedo, vec3 n, vec3 view_dir, float specular, float shininess,
           float translucency, bool two_sided, float shadow, float sky_vis, float sun_vis) {
    if (two_sided && dot(n, view_dir) < 0.0) n = -n;
    float ndl = dot(n, sun_dir);
    float sun = shadow * sun_vis;
    vec3 ambient = albedo * mix(ground_color, sky_color, 0.5 + 0.5 * n.y) * sky_vis;
    vec3 diffuse = albedo * sun_color * max(ndl, 0.0) * sun;
    // A thin leaf scatters what it transmits mostly forward: a leaf between the
    // eye and the sun glows, most when the eye looks toward the sun (and then
    // about as bright as the leaf lit from the front, as real leaves are).
    float forward = pow(max(dot(-view_dir, sun_dir), 0.0), 4.0);
    vec3 through = albedo * vec3(1.0, 1.0, 0.55) * sun_color * translucency * max(-ndl, 0.0)
                 * (0.7 + 0.8 * forward) * sun;
    vec3 h = normalize(sun_dir + view_dir);
    vec3 spec = sun_color * specular * pow(max(dot(n, h), 0.0), shininess) * step(0.0, ndl) * sun;
    return ambient + diffuse + through + spec;
}

// Aerial perspective: distant surfaces fade into the air's colour, so the far
// edge of the loaded world dissolves instead of ending. The air scatters blue
// more than red (extinction per channel 0.55 : 0.8 : 1.0, Rayleigh-like), so a
// forest turns blue-grey with distance; toward the sun the haze is brighter and
// warmer (forward scattering). Zero density (an unset uniform) changes nothing.
uniform vec3 fog_color;
uniform float fog_density;   // per metre, for the blue channel
uniform vec3 fog_origin;     // the eye

// f: how much of the air (per channel) lies between the eye and ``world``; air: its colour there.
void fog_terms(vec3 world, out vec3 f, out vec3 air) {
    vec3 ray = world - fog_origin;
    float d = length(ray);
    f = clamp(1.0 - exp(-fog_density * d * vec3(0.55, 0.8, 1.0)), 0.0, 1.0);
    float toward_sun = pow(max(dot(ray / max(d, 1e-6), sun_dir), 0.0), 8.0);
    air = clamp(mix(fog_color, fog_color * vec3(1.12, 1.04, 0.9) + vec3(0.06, 0.05, 0.02), toward_sun), 0.0, 1.0);
}

vec3 apply_fog(vec3 srgb, vec3 world) {
    vec3 f, air;
    fog_terms(world, f, air);
    return mix(srgb, air, f);
}
