// Sky gradient from the fog (horizon) colour to the zenith, with a sun glow.
uniform mat4 m_inv_view_proj;
uniform vec3 fog_color;
uniform vec3 zenith_color;
uniform vec3 sun_dir;
in vec2 v_ndc;
out vec4 f_color;
void main() {
    vec4 far = m_inv_view_proj * vec4(v_ndc, 1.0, 1.0);
    vec4 near = m_inv_view_proj * vec4(v_ndc, -1.0, 1.0);
    vec3 ray = normalize(far.xyz / far.w - near.xyz / near.w);
    float up = clamp(ray.y, 0.0, 1.0);
    float mu = max(dot(ray, sun_dir), 0.0);
    // zenith to horizon, a brighter haze band at the horizon, a wide warm halo
    // around the sun (forward scattering) and the sun's disc
    vec3 c = mix(fog_color, zenith_color, pow(up, 0.6));
    c = mix(c, fog_color * 1.08, exp(-12.0 * up) * 0.5);
    c += vec3(0.16, 0.12, 0.06) * pow(mu, 8.0) * (1.0 - 0.6 * up);
    c += vec3(1.0, 0.9, 0.7) * pow(mu, 900.0) * 0.8;
    f_color = vec4(clamp(c, 0.0, 1.0), 1.0);
}
