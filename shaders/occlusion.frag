// Nothing is written (colour and depth masks are off): only whether a sample passed counts.
out vec4 f_color;
void main() { f_color = vec4(1.0); }
