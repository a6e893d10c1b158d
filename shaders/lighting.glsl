// Shared lighting model: the geometry and the billboards both call shade(),
// so a billboard lit from its normal texture matches the plant it replaces.
uniform vec3 sun_dir;       // unit, world space, pointing toward the sun
uniform vec3 sun_color;
uniform vec3 sky_color;     // hemisphere ambient from above
uniform vec3 ground_color;  // and from below

vec3 srgb_to_linear(vec3 c) { return pow(c, vec3(2.2)); }
vec3 linear_to_srgb(vec3 c) { return pow(clamp(c, 0.0, 1.0), vec3(1.0 / 2.2)); }

// n: surface normal; view_dir: unit vector from the surface to the eye.
// two_sided leaves flip n toward the viewer (paper, sec. 3) so both faces light.
// translucency lets light from behind a leaf through, tinted yellow-green.
vec3 shade(vec3 albedo, vec3 n, vec3 view_dir, float specular, float shininess,
           float translucency, bool two_sided, float shadow) {
    if (two_sided && dot(n, view_dir) < 0.0) n = -n;
    float ndl = dot(n, sun_dir);
    vec3 ambient = albedo * mix(ground_color, sky_color, 0.5 + 0.5 * n.y);
    vec3 diffuse = albedo * sun_color * max(ndl, 0.0) * shadow;
    vec3 through = albedo * vec3(1.0, 1.0, 0.55) * sun_color * translucency * max(-ndl, 0.0) * shadow;
    vec3 h = normalize(sun_dir + view_dir);
    vec3 spec = sun_color * specular * pow(max(dot(n, h), 0.0), shininess) * step(0.0, ndl) * shadow;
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

vec3 apply_fog(vec3 srgb, vec3 world) {
    vec3 ray = world - fog_origin;
    float d = length(ray);
    vec3 f = 1.0 - exp(-fog_density * d * vec3(0.55, 0.8, 1.0));
    float toward_sun = pow(max(dot(ray / max(d, 1e-6), sun_dir), 0.0), 8.0);
    vec3 air = mix(fog_color, fog_color * vec3(1.12, 1.04, 0.9) + vec3(0.06, 0.05, 0.02), toward_sun);
    return mix(srgb, clamp(air, 0.0, 1.0), clamp(f, 0.0, 1.0));
}
