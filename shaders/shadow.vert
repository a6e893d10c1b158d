// Depth from the light: the pre-lit bake's shadow map (one plant), or (INSTANCED)
// the renderer's sun shadow map of many plants' clouds, each with its position,
// scale and yaw (shared/render/passes/instances.py).
in vec3 in_position;
in vec2 in_texcoord_0;
#ifdef INSTANCED
in vec4 in_instance;      // x, y, z, scale
in vec3 in_yaw_threshold; // cos yaw, sin yaw, (unused) alpha threshold
#endif
uniform mat4 m_light;
out vec2 v_uv;
void main() {
    v_uv = in_texcoord_0;
#ifdef INSTANCED
    mat3 yaw = mat3(in_yaw_threshold.x, 0.0, -in_yaw_threshold.y, 0.0, 1.0, 0.0,
                    in_yaw_threshold.y, 0.0, in_yaw_threshold.x);
    gl_Position = m_light * vec4(yaw * in_position * in_instance.w + in_instance.xyz, 1.0);
#else
    gl_Position = m_light * vec4(in_position, 1.0);
#endif
}
