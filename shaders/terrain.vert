// Terrain tiles: a height-field grid mesh per tile, in world coordinates.
in vec3 in_position;
in vec3 in_normal;
uniform mat4 m_proj;
uniform mat4 m_view;
out vec3 v_world;
out vec3 v_normal;
void main() {
    v_world = in_position;
    v_normal = in_normal;
    gl_Position = m_proj * m_view * vec4(in_position, 1.0);
}
