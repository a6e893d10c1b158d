// A screen-space rectangle for the statistics line (pixels from the top-left).
in vec2 in_position;
uniform vec4 rect;        // x, y, w, h in pixels
uniform vec2 screen;      // viewport size in pixels
out vec2 v_uv;
void main() {
    vec2 p = rect.xy + in_position * rect.zw;
    v_uv = vec2(in_position.x, 1.0 - in_position.y);
    gl_Position = vec4(p.x / screen.x * 2.0 - 1.0, 1.0 - p.y / screen.y * 2.0, 0.0, 1.0);
}
