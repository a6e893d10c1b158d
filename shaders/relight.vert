// The lighting atlas of horizon slices (shared/render/passes/billboards.py, BillboardPass.relight):
// each slice is drawn flat over its own rectangle of the atlas, one fragment a texel, so that the
// texel's lighting is worked out once for a sun instead of once a fragment every frame.
in vec3 in_normal;
in vec2 in_texcoord_0;
out vec3 v_normal;
out vec2 v_uv;
void main() {
    v_normal = in_normal;
    v_uv = in_texcoord_0;
    gl_Position = vec4(in_texcoord_0 * 2.0 - 1.0, 0.0, 1.0);
}
