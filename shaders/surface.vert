// Canopy surface: the height field of a tile's crowns seen from above (shared/render/surface.py).
in vec3 in_position;     // world metres
in vec2 in_texcoord_0;   // in the surface's textures

uniform mat4 m_proj;
uniform mat4 m_view;

out vec3 v_world;
out vec2 v_uv;

void main() {
    v_world = in_position;
    v_uv = in_texcoord_0;
    gl_Position = m_proj * m_view * vec4(in_position, 1.0);
}
