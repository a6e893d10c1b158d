// Billboard-cloud quads: per-vertex position, atlas uv and the quad's normal.
in vec3 in_position;
in vec3 in_normal;
in vec2 in_texcoord_0;

uniform mat4 m_proj;
uniform mat4 m_view;
uniform mat4 m_model;

out vec3 v_world;
out vec3 v_normal;
out vec2 v_uv;

void main() {
    vec4 world = m_model * vec4(in_position, 1.0);
    v_world = world.xyz;
    v_normal = mat3(m_model) * in_normal;
    v_uv = in_texcoord_0;
    gl_Position = m_proj * m_view * world;
}
