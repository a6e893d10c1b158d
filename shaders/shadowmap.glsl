// Run-time sun shadows from the renderer's shadow map (plants of the near and
// middle rings seen from the sun; shared/render/passes/shadow_map.py). The
// result goes into shade()'s shadow argument. Programs drawn without a shadow
// map (the baker, the evaluator, --no-shadows) leave shadow_on false: factor 1.
// SHADOW_MAP 0, CANOPY_MAP 0: programs for what never meets the map or a canopy grid (the horizon's
// slices; terrain tiles beyond the map's ring, or under no far tile), whose factors are 1 at
// compile time. llvmpipe runs both sides of a branch: the run-time tests below returned 1.0 for
// such fragments after paying for the lookups anyway (a fifth of the horizon pass's CPU).
#ifndef SHADOW_MAP
#define SHADOW_MAP 1
#endif
#ifndef CANOPY_MAP
#define CANOPY_MAP 1
#endif
uniform bool shadow_on;
uniform sampler2DShadow shadow_map;   // depth from the sun, compared in hardware (bilinear PCF)
uniform mat4 m_shadow;                // world -> shadow-map uvw in [0, 1]
// normal offset (m, about 1.5 texels: no acne), a plant's own depth toward the sun that casts
// no shadow on it (m: its self-shadowing is the baked visibility's), fade start and end (m from
// the eye: the map's fitted ring gives way to the far tiles' canopy term)
uniform vec4 shadow_params;

// world: the shaded point; n: its normal (either side; turned toward the sun here);
// self_depth: metres toward the sun within which casters are ignored.
float shadow_factor(vec3 world, vec3 n, float self_depth) {
#if SHADOW_MAP == 0
    return 1.0;
#else
    if (!shadow_on) return 1.0;
    float d = length(world.xz - fog_origin.xz);
    if (d >= shadow_params.w) return 1.0;
    if (dot(n, sun_dir) < 0.0) n = -n;
    vec3 uvw = (m_shadow * vec4(world + n * shadow_params.x + sun_dir * self_depth, 1.0)).xyz;
    uvw.z = clamp(uvw.z, 0.0, 1.0);
    float o = 0.5 / float(textureSize(shadow_map, 0).x);
    // four bilinear compares half a texel apart: a 3x3-texel tent, soft edges
    float lit = 0.25 * (texture(shadow_map, uvw + vec3(-o, -o, 0.0)) + texture(shadow_map, uvw + vec3(o, -o, 0.0))
                      + texture(shadow_map, uvw + vec3(-o, o, 0.0)) + texture(shadow_map, uvw + vec3(o, o, 0.0)));
    return mix(lit, 1.0, smoothstep(shadow_params.z, shadow_params.w, d));
#endif
}

// leaves and bark: shadowed by other plants
float plant_shadow(vec3 world, vec3 n) { return shadow_factor(world, n, shadow_params.y); }
// the ground: by every plant above it, ferns included
float ground_shadow(vec3 world, vec3 n) { return shadow_factor(world, n, 0.0); }

// Beyond the map, the ground under a far or horizon tile: the sun through the tile's canopy,
// exp(-K LAI / sin(elevation)) (shared/render/canopy.py), LAI read where the sun's ray from
// this point crosses the leaves' mean height.
uniform bool canopy_on;
uniform sampler2D canopy_map;     // leaf area index over the tile's ground, rows along z
uniform vec4 canopy_box;          // x0, z0, 1 / size x, 1 / size z
uniform vec2 canopy_params;       // mean leaf height above the ground (m), extinction K

float canopy_factor(vec3 world) {
#if CANOPY_MAP == 0
    return 1.0;
#else
    if (!canopy_on) return 1.0;
    float sy = max(sun_dir.y, 0.1);
    vec2 q = world.xz + sun_dir.xz / sy * canopy_params.x;
    float lai = texture(canopy_map, (q - canopy_box.xy) * canopy_box.zw).r;
    return exp(-canopy_params.y * lai / sy);
#endif
}
