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
    vec3 c = mix(fog_color, zenith_color, pow(up, 0.6));
    c += vec3(1.0, 0.9, 0.7) * pow(max(dot(ray, sun_dir), 0.0), 200.0) * 0.6;
    f_color = vec4(c, 1.0);
}
