// Merged far tile: quantised vertices of many plants' coarse billboard clouds.
in vec3 in_position;     // 0..65535 inside the tile's box
in vec2 in_texcoord_0;   // 0..65535 inside the species' layer
in vec3 in_normal;       // -127..127
in float in_layer;
in vec2 in_rotation;     // cos, sin of the plant's yaw, -127..127

uniform mat4 m_proj;
uniform mat4 m_view;
uniform vec3 tile_min;
uniform vec3 tile_size;

out vec3 v_world;
out vec3 v_normal;
out vec2 v_uv;
flat out float v_layer;
flat out vec2 v_yaw;

void main() {
    vec3 world = tile_min + in_position / 65535.0 * tile_size;
    v_world = world;
    v_normal = in_normal / 127.0;
    v_uv = in_texcoord_0 / 65535.0;
    v_layer = in_layer;
    v_yaw = in_rotation / 127.0;
    gl_Position = m_proj * m_view * vec4(world, 1.0);
}
