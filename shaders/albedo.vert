// Unlit albedo for the standard image metric: plant geometry, or (CLOUD) the
// quads of a billboard cloud with their front normal.
in vec3 in_position;
in vec3 in_normal;
in vec2 in_texcoord_0;

uniform mat4 m_proj;
uniform mat4 m_view;

out vec3 v_normal;
out vec2 v_uv;

void main() {
    v_normal = in_normal;
    v_uv = in_texcoord_0;
    gl_Position = m_proj * m_view * vec4(in_position, 1.0);
}
