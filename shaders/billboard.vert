// Billboard-cloud quads: per-vertex position, atlas uv and the quad's normal;
// INSTANCED adds per-plant position, scale, yaw and alpha-test threshold.
#ifdef SLICE_SETS
// Horizon slices take their fog per vertex: past 45 m it changes slowly across a quad, and per
// fragment its exponentials and the sun's glow cost 18 of a 1024 x 768 horizon pass's 140 ms of CPU.
#include "lighting.glsl"
out vec3 v_fog;
out vec3 v_air;
uniform vec3 camera_pos;
uniform vec3 view_forward;
uniform bool ortho;
#endif
in vec3 in_position;
in vec3 in_normal;
in vec2 in_texcoord_0;
#ifdef INSTANCED
in vec4 in_instance;          // x, y, z, scale
in vec3 in_yaw_threshold;     // cos yaw, sin yaw, alpha threshold
// NDC y below which the plant lies behind what the last frame's depth holds there
// (shared/render/hidden_rows.py); cut off before rasterising while GL_CLIP_DISTANCE0 is on
in float in_clip;
in vec4 in_card_clip0;        // the same line for each of the cloud's first 16 billboards,
in vec4 in_card_clip1;        // used when it has no more (card_clips)
in vec4 in_card_clip2;
in vec4 in_card_clip3;
uniform bool card_clips;
flat out float v_threshold;
#else
uniform float clip_cards[MAX_CLIPPED_CARDS];  // the same line for each billboard of a cloud drawn whole
#endif
in float in_card;             // which billboard of the cloud the vertex belongs to

uniform mat4 m_proj;
uniform mat4 m_view;
uniform mat4 m_model;

out vec3 v_world;
out vec3 v_normal;
out vec2 v_uv;
flat out vec2 v_yaw;

void main() {
#ifdef INSTANCED
    mat3 yaw = mat3(in_yaw_threshold.x, 0.0, -in_yaw_threshold.y, 0.0, 1.0, 0.0,
                    in_yaw_threshold.y, 0.0, in_yaw_threshold.x);
    vec4 world = vec4(yaw * in_position * in_instance.w + in_instance.xyz, 1.0);
    v_normal = yaw * in_normal;
    v_yaw = in_yaw_threshold.xy;
    v_threshold = in_yaw_threshold.z;
#else
    vec4 world = m_model * vec4(in_position, 1.0);
    v_normal = mat3(m_model) * in_normal;
    v_yaw = vec2(1.0, 0.0);
#endif
    v_world = world.xyz;
    v_uv = in_texcoord_0;
#ifdef SLICE_SETS
    fog_terms(v_world, v_fog, v_air);
#endif
    gl_Position = m_proj * m_view * world;
#ifdef INSTANCED
    float clip_y = in_clip;
    if (card_clips) {
        int k = int(in_card);
        vec4 q = k < 4 ? in_card_clip0 : (k < 8 ? in_card_clip1 : (k < 12 ? in_card_clip2 : in_card_clip3));
        clip_y = q[k & 3];
    }
#else
    float clip_y = in_card < float(MAX_CLIPPED_CARDS) ? clip_cards[int(in_card)] : -2.0;
#endif
    gl_ClipDistance[0] = gl_Position.y - clip_y * gl_Position.w;
#ifdef SLICE_CUT
    // Where its set's share w (billboard.frag) is under SLICE_CUT_SHARE, a slice is cut before it
    // is rasterised. Across the slice the eye's offset d along its normal is the same at every
    // point, along it the offset s is affine, and w < share is |d| < SLICE_CUT |s|: two lines,
    // exact as clip distances (GL_CLIP_DISTANCE1 and 2, on for the horizon pass).
    vec2 eye_h = (ortho ? -view_forward : camera_pos - v_world).xz;
    vec2 qn = normalize(v_normal.xz);
    float d = abs(dot(eye_h, qn));
    float s = dot(eye_h, vec2(-qn.y, qn.x));
    gl_ClipDistance[1] = d - SLICE_CUT * s;
    gl_ClipDistance[2] = d + SLICE_CUT * s;
#endif
}
