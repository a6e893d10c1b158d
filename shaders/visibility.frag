// Encoded visibility of the world point in each texel (shared/render/visibility.py):
// the shadow test against the plant's depth from VIS_DIRECTIONS directions, fitted
// by least squares with a + bx dx + bz dz; out (a, 0.5 + 0.5 bx, 0.5 + 0.5 bz, 1).
uniform sampler2D positions;       // xyz world point, alpha > 0 where covered
uniform sampler2DShadow maps;      // one depth tile per direction
uniform mat4 m_lookup[VIS_DIRECTIONS];   // world -> tile texture coordinates and depth
uniform vec3 weights[VIS_DIRECTIONS];    // least-squares weights of (a, bx, bz)
uniform float bias;                // depth units
out vec4 f_vis;

void main() {
    vec4 p = texelFetch(positions, ivec2(gl_FragCoord.xy), 0);
    if (p.a <= 0.0) {
        f_vis = vec4(0.0);
        return;
    }
    vec3 fit = vec3(0.0);
    for (int k = 0; k < VIS_DIRECTIONS; k++) {
        vec3 s = (m_lookup[k] * vec4(p.xyz, 1.0)).xyz;
        fit += weights[k] * texture(maps, vec3(s.xy, s.z - bias));
    }
    f_vis = vec4(clamp(fit.x, 0.0, 1.0), clamp(0.5 + 0.5 * fit.yz, 0.0, 1.0), 1.0);
}
