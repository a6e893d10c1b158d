// Terrain tiles: a height-field grid mesh per tile, in world coordinates.
// Below the world's water level the ground is under a lake: the vertex is lifted
// to the flat water surface and marked wet for the fragment shader.
in vec3 in_position;
in vec3 in_normal;
uniform mat4 m_proj;
uniform mat4 m_view;
uniform float water_level;   // very low when the world has no water
out vec3 v_world;
out vec3 v_normal;
out float v_depth;           // metres of water above the ground, 0 on land
void main() {
    vec3 p = in_position;
    v_depth = max(water_level - p.y, 0.0);
    p.y = max(p.y, water_level);
    v_world = p;
    v_normal = in_normal;
    gl_Position = m_proj * m_view * vec4(p, 1.0);
}
