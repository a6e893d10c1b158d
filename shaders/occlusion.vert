// Occlusion queries: a tile's bounding box, from a unit cube scaled into place.
in vec3 in_position;
uniform mat4 m_proj;
uniform mat4 m_view;
uniform vec3 box_min;
uniform vec3 box_size;
void main() {
    gl_Position = m_proj * m_view * vec4(box_min + in_position * box_size, 1.0);
}
