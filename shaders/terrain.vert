// Terrain tiles: a height-field grid mesh per tile, in world coordinates.
// Below the world's water level the ground is under a lake: the vertex is lifted
// to the flat water surface. Its depth is passed signed, so that the shore is where the
// interpolated ground crosses the water level inside a triangle, not along the grid's
// cells (a clamped depth is positive over every triangle that touches water).
in vec3 in_position;
in vec3 in_normal;
uniform mat4 m_proj;
uniform mat4 m_view;
uniform float water_level;   // very low when the world has no water
out vec3 v_world;
out vec3 v_normal;
out float v_depth;           // metres of water above the ground, negative on land
void main() {
    vec3 p = in_position;
    v_depth = water_level - p.y;
    p.y = max(p.y, water_level);
    v_world = p;
    v_normal = in_normal;
    gl_Position = m_proj * m_view * vec4(p, 1.0);
}
