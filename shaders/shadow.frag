uniform sampler2D texture0;
uniform bool is_leaf;
in vec2 v_uv;
void main() {
    if (is_leaf && texture(texture0, v_uv).a < 0.5) discard;
}
