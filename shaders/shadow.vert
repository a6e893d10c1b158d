// Depth from the light, for the pre-lit bake's shadow map.
in vec3 in_position;
in vec2 in_texcoord_0;
uniform mat4 m_light;
out vec2 v_uv;
void main() {
    v_uv = in_texcoord_0;
    gl_Position = m_light * vec4(in_position, 1.0);
}
