// Unlit albedo for the standard image metric: plant geometry, or (CLOUD) the
// quads of a billboard cloud with their front normal.
//
// VIEWS (a count): one instanced draw renders every view, instance i into tile i of a
// grid of TILES_X columns over the framebuffer. Nothing clips at a tile's edge: what lies
// within the plant's bounding sphere (the views' extent) stays in its tile (moved cloud
// geometry reached 0.79 of it on three models), and one draw instead of one per view
// lets llvmpipe's threads rasterise all views at once.
in vec3 in_position;
in vec3 in_normal;
in vec2 in_texcoord_0;

uniform mat4 m_proj;
#ifdef VIEWS
uniform mat4 m_views[VIEWS];
uniform vec2 tile_scale;      // one tile's share of the framebuffer, per axis
#else
uniform mat4 m_view;
#endif

out vec3 v_normal;
out vec2 v_uv;

void main() {
    v_normal = in_normal;
    v_uv = in_texcoord_0;
#ifdef VIEWS
    vec4 p = m_proj * m_views[gl_InstanceID] * vec4(in_position, 1.0);
    vec2 tile = vec2(gl_InstanceID % TILES_X, gl_InstanceID / TILES_X);
    p.xy = ((p.xy / p.w * 0.5 + 0.5) + tile) * tile_scale * 2.0 - 1.0;
    gl_Position = vec4(p.xy, p.z / p.w, 1.0);
#else
    gl_Position = m_proj * m_view * vec4(in_position, 1.0);
#endif
}
