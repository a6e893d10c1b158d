// Unlit albedo with coverage in alpha, for the standard image metric.
//
// Geometry: a surface whose normal faces away from the viewer is pushed back
// in depth, so of two coincident leaf sides (upper and lower, as plant
// simulators export them) the one facing the viewer shows; a lone leaf still
// shows from behind. CLOUD: a quad seen from behind shows its back atlas when
// the cloud has one (two-sided colour), with the front atlas's coverage.
// COVERAGE: only whether a surface covers (into a one-channel target without depth):
// no depth written, no back-face test, no colour fetched beyond the coverage's.
uniform sampler2D texture0;   // geometry: material texture; cloud: front colour atlas
uniform sampler2D texture1;   // cloud: back colour atlas
uniform bool has_back;
uniform float alpha_cutoff;
uniform vec3 view_forward;    // orthographic views: the direction the camera looks

in vec3 v_normal;
in vec2 v_uv;
out vec4 f_color;

const float BACKFACE_DEPTH_BIAS = 1e-4;

void main() {
    vec4 tex = texture(texture0, v_uv);
    if (tex.a < alpha_cutoff) discard;
#ifdef COVERAGE
    f_color = vec4(1.0);
#else
    bool facing = dot(v_normal, view_forward) < 0.0;
#ifdef CLOUD
    if (!facing && has_back) tex.rgb = texture(texture1, v_uv).rgb;
    gl_FragDepth = gl_FragCoord.z;
#else
    gl_FragDepth = facing ? gl_FragCoord.z : min(gl_FragCoord.z + BACKFACE_DEPTH_BIAS, 1.0);
#endif
    f_color = vec4(tex.rgb, 1.0);
#endif
}
