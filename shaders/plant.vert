// Plant geometry: one model with a model matrix, or (INSTANCED) many plants
// with a per-instance position, scale, yaw and crossfade keep fraction.
// The baked visibility is per vertex: the sun's share is evaluated here, once.
#include "lighting.glsl"

in vec3 in_position;
in vec3 in_normal;
in vec2 in_texcoord_0;
in vec3 in_visibility;  // encoded as shared/render/visibility.py, / 255; (1, 0.5, 0.5) sees everything
#ifdef INSTANCED
in float in_rank;       // crossfade order: 0 bark, (0, 1] leaves
in vec4 in_instance;    // x, y, z, scale
in vec3 in_yaw_keep;    // cos yaw, sin yaw, keep fraction
flat out float v_keep;
#endif

uniform mat4 m_proj;
uniform mat4 m_view;
uniform mat4 m_model;

out vec3 v_world;
out vec3 v_normal;
out vec2 v_uv;
out vec2 v_vis;         // sky visibility, sun visibility

void main() {
#ifdef INSTANCED
    mat3 yaw = mat3(in_yaw_keep.x, 0.0, -in_yaw_keep.y, 0.0, 1.0, 0.0, in_yaw_keep.y, 0.0, in_yaw_keep.x);
    vec4 world = vec4(yaw * in_position * in_instance.w + in_instance.xyz, 1.0);
    v_normal = yaw * in_normal;
    v_keep = in_yaw_keep.z;
    vec3 sun_obj = transpose(yaw) * sun_dir;
    if (in_rank > in_yaw_keep.z) {
        // Leaves past this plant's keep fraction: move outside the clip volume,
        // so their triangles are dropped without a draw call of their own.
        gl_Position = vec4(2.0, 2.0, 2.0, 1.0);
        v_world = world.xyz;
        v_uv = in_texcoord_0;
        return;
    }
#else
    vec4 world = m_model * vec4(in_position, 1.0);
    v_normal = mat3(m_model) * in_normal;
    vec3 sun_obj = normalize(transpose(mat3(m_model)) * sun_dir);
#endif
    v_vis = vec2(in_visibility.x, sun_visibility(in_visibility, sun_obj));
    v_world = world.xyz;
    v_uv = in_texcoord_0;
    gl_Position = m_proj * m_view * world;
}
