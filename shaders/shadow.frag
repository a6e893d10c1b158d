uniform sampler2D texture0;
uniform bool is_leaf;
#ifdef INSTANCED
uniform float uv_x;   // 0.5 where texture0 holds a cloud's front | back colour (the coverage is in both)
#else
const float uv_x = 1.0;   // a plant's own textures
#endif
in vec2 v_uv;
void main() {
    if (is_leaf && texture(texture0, vec2(v_uv.x * uv_x, v_uv.y)).a < 0.5) discard;
}
