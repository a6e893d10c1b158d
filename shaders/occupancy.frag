// bench/shading_occupancy.py: coverage first, then a fixed amount of arithmetic standing in for
// the lighting, so that the time per covered pixel shows how llvmpipe's SIMD blocks are filled.
uniform sampler2D tex;
out vec4 f_color;

void main() {
    vec4 a = texelFetch(tex, ivec2(gl_FragCoord.xy), 0);
    if (a.a < 0.5) discard;
    vec3 x = a.rgb;
    for (int i = 0; i < 24; i++) x = pow(abs(sin(x * 1.7 + float(i))), vec3(1.3));
    f_color = vec4(x, 1.0);
}
